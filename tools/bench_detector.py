#!/usr/bin/env python3
"""Detector benchmark: accuracy, false readings, the report's method, speed.

    .venv/bin/python tools/bench_detector.py [--cases 2000] [--distractors 10000]
                                             [--seed 1] [--out build/bench] [--quick]

Parts (figures in OUT/detector.json and OUT/detector.md, the Markdown also on
standard output):

1. Accuracy. --cases scenes drawn over the whole docs/conventions.md section 4 envelope
   (plim.render.sample_scene), rendered with noise, read by the real C detector
   (build/lib/libplim.so through plim.native.Detector). Error = detected minus
   true position in bits, wrapped into (-period/2, period/2]. A *wrong
   reading* is a valid one with |error| > 0.5 bit; RMS, p99 and max are over
   the valid readings that are not wrong. Then the same figures per bin of
   every scene parameter, and the status codes of the invalid readings.
2. False readings. --distractors profiles that are not the configured tape
   (family 16 ID 0), split evenly over the kinds of plim.render.DISTRACTOR_KINDS,
   "other_id" (family 16 tapes of other IDs) and "marker" (the report's marker
   families 7-10). Any valid reading is a false reading.
3. Reference. The accuracy cases (the first 500 with --quick) through
   plim.reference.detect (the report's method in numpy, len_check 32), same
   figures side by side, and the mean time per profile of both (the C time is
   through ctypes, call overhead included); shown in the accuracy section.
4. Speed. `plim-bench det` on 64 typical profiles at each of N = 256, 1024,
   4096: ns per profile of the C detector and of a plain summing pass.
5. Tracking. Every accuracy case again through plim_det_run_prior() with a
   window of +-2 bits around the truth, in the truth's direction, with the
   scene's pixels per bit as the pitch hint: availability (overall and for
   views of 32..63 bits with dirt), wrong readings, RMS and p99 against the
   cold readings of the same cases. Then the cost of a tracked frame against
   a cold one on the speed profiles: `plim-bench track` (time, each N) and
   valgrind's callgrind on `plim-bench track --once` (instructions per
   profile at N = 1024; valgrind is installed by tools/install-deps.sh when
   missing, as root).
6. sigma. The fraction of valid readings (cold and tracked) within 1, 2 and
   3 sigma_q16 of the truth, by kind of view.

Goals (exit status): no wrong reading; availability >= 99 %; RMS <= 0.01 bit;
p99 <= 0.04 bit; no false valid reading; <= 5000 ns per 1024-sample profile
and within 30x of the summing pass (plim-bench det); no wrong tracked
reading; |error| <= 2 sigma for 93..97 % and <= 3 sigma for >= 99.5 % of
the valid readings. (The cost of a tracked frame, at most 1/4 of a cold one,
is tools/bench_tracking.py's goal, on a trajectory through the device
layer; here each profile comes alone with a prior, no last frame's grid:
the tracked pipeline's cost, reported, not a goal.) OUT/detector_failures.txt
holds the profiles behind wrong readings, the largest errors and false
readings, as text that plim-detect reads.

Case i of the accuracy part is reproducible on its own:
    rng = np.random.default_rng([seed, 1, i]); scene = sample_scene(rng);
    profile = render_profile(scene, rng)
(distractors: [seed, 2, kind index, j]; speed profiles: [seed, 3, N, j],
their priors in OUT/det_priors.txt).

Exit status 0 when every goal holds, 1 when one does not (each failed goal
is printed), 2 for bad options.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from plim import native, reference, render  # noqa: E402
from plim.sequence import primitive_polys, reciprocal  # noqa: E402
from plim.verify import WRONG_BITS, nice, summary, wrap_error  # noqa: E402  (one definition)

DEGREE = 16
POLY = 0x1002D                  # family 16, ID 0 (docs/conventions.md section 1)
PERIOD = (1 << DEGREE) - 1
REF_LEN_CHECK = 32
SPEED_SIZES = (256, 1024, 4096)
SPEED_PER_SIZE = 64
MARKER_FAMILIES = (7, 8, 9, 10)
EXAMPLES = 20                   # wrong / false readings kept in full per list

GOALS = {
    "wrong": 0,                 # wrong readings (C detector)
    "valid_pct": 99.0,          # availability over the envelope, at least
    "rms_bits": 0.01,           # at most
    "p99_bits": 0.04,           # at most
    "false_valid": 0,           # valid readings of distractors
    "det_ns_1024": 5000.0,      # plim-bench det, N = 1024, at most
    "ratio_1024": 30.0,         # detector / summing pass at N = 1024, at most
    "lean_ns_1024": 8000.0,     # the lean cold path's: plim-bench det, N = 1024, at most
    "lean_ratio_1024": 25.0,    # and against the summing pass, at most
    "ref_speedup": 100.0,       # the numpy reference's time over C's, its cases, at least
    "track_wrong": 0,           # wrong tracked readings
    "sigma2": (93.0, 97.0),     # % of valid readings within 2 sigma
    "sigma3": 99.5,             # % within 3 sigma, at least
}
TRACK_HALF = 2.0                # the tracking window: truth +- this, bits


# --------------------------------------------------------------------------
# helpers


def fmt(v, nd=4, pct=False):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if pct:
        return f"{v:.2f} %"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{v:.{nd}f}"


def md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(lines)


def file_id(path) -> str:
    """sha256 (12 hex digits) and modification time of a build product."""
    import hashlib
    try:
        data = Path(path).read_bytes()
        mtime = datetime.datetime.fromtimestamp(Path(path).stat().st_mtime)
        return f"sha256 {hashlib.sha256(data).hexdigest()[:12]}, built {mtime:%H:%M:%S}"
    except OSError:
        return "missing"


def git_state() -> str:
    try:
        return subprocess.run(["git", "-C", str(REPO), "describe", "--always", "--dirty"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# --------------------------------------------------------------------------
# 1. accuracy cases

#: parameter name -> (label, function(scene) -> value, binning)
#: binning: "q4" = quartiles of the sample (the last bin closed); "cat" = one
#: bin per distinct value; a list = fixed bins (label, lo, hi), lo <= x < hi.
PARAMS = [
    ("n", "samples N", lambda s: s.n,
     [("128..255", 128, 256), ("256..511", 256, 512), ("512..1023", 512, 1024),
      ("1024..4096", 1024, 4097)]),
    ("ppb", "pixels per bit", lambda s: s.ppb, "q4"),
    ("bits_in_view", "bits in view N/ppb", lambda s: s.n / s.ppb,
     [("[32, 64)", 32, 64), ("[64, 128)", 64, 128), ("[128, 256)", 128, 256),
      (">= 256", 256, math.inf)]),
    ("blur_px", "blur sigma, px", lambda s: s.blur_px, "q4"),
    ("blur_bits", "blur sigma, bits", lambda s: s.blur_px / s.ppb, "q4"),
    ("motion_bits", "motion blur, bits", lambda s: s.motion_bits, "q4"),
    ("cnr", "contrast-to-noise", lambda s: s.cnr, "q4"),
    ("tilt", "tilt scale change", lambda s: s.tilt, "q4"),
    ("distortion", "lens distortion", lambda s: s.distortion, "q4"),
    ("spread_bits", "ink spread, bits", lambda s: s.spread_bits, "q4"),
    ("black", "black reflectance", lambda s: s.black, "q4"),
    ("level", "illumination level", lambda s: s.level, "q4"),
    ("gradient", "illumination gradient", lambda s: s.gradient, "q4"),
    ("vignetting", "vignetting", lambda s: s.vignetting, "q4"),
    ("dirt_blobs", "dirt blobs", lambda s: len(s.dirt), "cat"),
    ("depth", "sample depth, bits", lambda s: s.depth, "cat"),
    ("rows", "rows summed", lambda s: s.rows,
     [("1", 1, 2), ("2..4", 2, 5), ("5..16", 5, 17), (">= 17", 17, math.inf)]),
    ("direction", "direction", lambda s: "reverse" if s.reverse else "forward", "cat"),
]


def make_case(seed: int, i: int):
    rng = np.random.default_rng([seed, 1, i])
    scene = render.sample_scene(rng)
    return scene, render.render_profile(scene, rng)


def timed(det, prof):
    """(result, seconds) of one det.run(prof), ctypes included."""
    t0 = time.perf_counter()
    r = det.run(prof)
    return r, time.perf_counter() - t0


def run_accuracy(det, seed: int, cases: int):
    scenes, profiles, results = [], [], []
    t_c = 0.0
    for i in range(cases):
        scene, prof = make_case(seed, i)
        r, dt = timed(det, prof)
        t_c += dt
        scenes.append(scene)
        profiles.append(prof)
        results.append(r)
    return scenes, profiles, results, t_c / max(cases, 1)


def errors_of(scenes, results, key="position_bits"):
    valid = np.array([bool(r["valid"]) for r in results])
    err = np.array([wrap_error(r[key], s.position_bits) if r["valid"] else np.nan
                    for s, r in zip(scenes, results)])
    return valid, err


def breakdown(scenes, valid, err):
    out = []
    for name, label, fn, binning in PARAMS:
        vals = [fn(s) for s in scenes]
        bins = []
        if binning == "cat":
            for v in sorted(set(vals)):
                sel = np.array([x == v for x in vals])
                bins.append((str(v), sel))
        else:
            x = np.array(vals, dtype=np.float64)
            if binning == "q4":
                edges = list(np.quantile(x, [0.0, 0.25, 0.5, 0.75, 1.0]))
                for k in range(4):
                    lo, hi = edges[k], edges[k + 1]
                    if k == 3:
                        bins.append((f"[{nice(lo)}, {nice(hi)}]", (x >= lo) & (x <= hi)))
                    else:
                        bins.append((f"[{nice(lo)}, {nice(hi)})", (x >= lo) & (x < hi)))
            else:
                for lab, lo, hi in binning:
                    bins.append((lab, (x >= lo) & (x < hi)))
        rows = []
        for lab, sel in bins:
            if not sel.any():
                continue
            s = summary(valid[sel], err[sel])
            s["bin"] = lab
            rows.append(s)
        out.append({"param": name, "label": label, "bins": rows})
    return out


def status_table(results):
    counts = {}
    for r in results:
        if not r["valid"]:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


def scene_brief(s) -> str:
    return (f"n={s.n} ppb={s.ppb:.2f} view={s.n / s.ppb:.0f} blur={s.blur_px / s.ppb:.2f}b "
            f"motion={s.motion_bits:.2f} cnr={s.cnr:.0f} black={s.black:.2f} "
            f"dirt={len(s.dirt)} depth={s.depth}x{s.rows} "
            f"{'rev' if s.reverse else 'fwd'}")


def prior_of(scene):
    """The tracking window of a case: the truth +- TRACK_HALF bits (kept
    inside the period: the caller's wrap handling), its direction and its
    pixels per bit."""
    t = scene.position_bits
    per = (1 << int(scene.degree)) - 1
    return {"lo_bits": max(0.0, t - TRACK_HALF), "hi_bits": min(per - 2.0 ** -16, t + TRACK_HALF),
            "reverse": bool(scene.reverse), "ppb": float(scene.ppb)}


def run_tracked(det, scenes, profiles):
    results = []
    t = 0.0
    for scene, prof in zip(scenes, profiles):
        t0 = time.perf_counter()
        results.append(det.run_prior(prof, prior_of(scene)))
        t += time.perf_counter() - t0
    return results, t / max(len(profiles), 1)


def small_dirty(scene) -> bool:
    return 32 <= scene.n / scene.ppb < 64 and len(scene.dirt) > 0


SIGMA_KINDS = [
    ("32..63 bits, no dirt", lambda s: s.n / s.ppb < 64 and not s.dirt),
    ("32..63 bits, dirt", lambda s: s.n / s.ppb < 64 and bool(s.dirt)),
    ("64..127 bits", lambda s: 64 <= s.n / s.ppb < 128),
    ("128..255 bits", lambda s: 128 <= s.n / s.ppb < 256),
    (">= 256 bits", lambda s: s.n / s.ppb >= 256),
    ("contrast-to-noise < 30", lambda s: s.cnr < 30),
    ("contrast-to-noise >= 100", lambda s: s.cnr >= 100),
]


def sigma_table(scenes, cold, tracked):
    """Rows (kind, mode, readings, % within 1, 2, 3 sigma): every valid
    reading, cold and tracked, of each kind of view."""
    rows = []
    kinds = [("all", lambda s: True)] + SIGMA_KINDS
    for kind, sel in kinds:
        for mode, res in (("cold", cold), ("tracked", tracked), ("both", None)):
            z = []
            for i, s in enumerate(scenes):
                if not sel(s):
                    continue
                for r in ([cold[i], tracked[i]] if res is None else [res[i]]):
                    if r["valid"] and r["sigma_bits"] > 0:
                        z.append(abs(wrap_error(r["position_bits"], s.position_bits))
                                 / r["sigma_bits"])
            z = np.array(z)
            rows.append({"kind": kind, "mode": mode, "readings": int(len(z)),
                         **{f"within{k}": (100.0 * float((z <= k).mean()) if len(z) else None)
                            for k in (1, 2, 3)}})
    return rows


# --------------------------------------------------------------------------
# 2. distractors


def distractor_kinds():
    return list(render.DISTRACTOR_KINDS) + ["other_id", "marker"]


def other_id_polys():
    """Family 16 polynomials other than the configured one and its reciprocal
    (a tape of the reciprocal polynomial is, bit for bit, the configured tape
    read in reverse: reading it is correct, not false)."""
    recip = reciprocal(POLY, DEGREE)
    return [int(p) for p in primitive_polys(DEGREE) if int(p) not in (POLY, recip)]


def make_distractor(seed: int, kind_index: int, kind: str, j: int, polys16, marker_polys):
    """(profile, description) of distractor j of one kind."""
    rng = np.random.default_rng([seed, 2, kind_index, j])
    if kind in render.DISTRACTOR_KINDS:
        n = int(rng.integers(128, 4097))
        return render.render_distractor(kind, rng, n), {"n": n}
    if kind == "other_id":
        n = int(rng.integers(128, 4097))
        k = int(rng.integers(0, len(polys16)))
        scene = render.sample_scene(rng, degree=DEGREE, poly=polys16[k], n=n)
    else:  # marker: the renderer narrows n and ppb to what a short period holds
        degree = MARKER_FAMILIES[int(rng.integers(0, len(MARKER_FAMILIES)))]
        fam = marker_polys[degree]
        scene = render.sample_scene(rng, degree=degree, poly=fam[int(rng.integers(0, len(fam)))])
    return render.render_profile(scene, rng), {
        "n": int(scene.n), "degree": int(scene.degree), "poly": f"0x{int(scene.poly):X}",
        "ppb": float(scene.ppb), "position_bits": float(scene.position_bits)}


SLOW_KEEP = 8   # the slowest calls of a kind, timed again
SLOW_REPEAT = 5  # times each, keeping the best


def slowest_call(det, slow):
    """(seconds, N): the slowest of the candidates, each timed again
    SLOW_REPEAT times and taken at its best, so that a call interrupted by
    the machine does not count as slow."""
    best = (0.0, 0)
    for _, _, prof in slow:
        t = min(timed(det, prof)[1] for _ in range(SLOW_REPEAT))
        if t > best[0]:
            best = (t, len(prof))
    return best




def run_distractors(det, seed: int, total: int):
    kinds = distractor_kinds()
    per = [total // len(kinds) + (1 if k < total % len(kinds) else 0) for k in range(len(kinds))]
    polys16 = other_id_polys()
    marker_polys = {m: [int(p) for p in primitive_polys(m)] for m in MARKER_FAMILIES}
    out = []
    false_profiles = []
    for ki, (kind, count) in enumerate(zip(kinds, per)):
        statuses = {}
        false = []
        slow = []  # the SLOW_KEEP slowest calls: (seconds, j, profile)
        for j in range(count):
            prof, desc = make_distractor(seed, ki, kind, j, polys16, marker_polys)
            r, dt = timed(det, prof)
            if len(slow) < SLOW_KEEP or dt > slow[-1][0]:
                slow = sorted(slow + [(dt, j, prof)], key=lambda x: -x[0])[:SLOW_KEEP]
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
            if r["valid"]:
                ex = {"j": j, **desc, "position_bits": r["position_bits"],
                      "direction": r["direction"], "bits": r["bits"], "errors": r["errors"],
                      "false_log2": r.get("false_log2", float("nan")), "margin": r.get("margin"),
                      "quality": r["quality"]}
                false.append(ex)
                if len(false) <= EXAMPLES:
                    false_profiles.append((f"distractor {kind} j={j} (rng [{seed}, 2, {ki}, {j}])",
                                           prof))
        slowest = slowest_call(det, slow)
        out.append({"kind": kind, "profiles": count, "false_valid": len(false),
                    "slowest_us": slowest[0] * 1e6, "slowest_n": slowest[1],
                    "statuses": dict(sorted(statuses.items(), key=lambda kv: -kv[1])),
                    "examples": false[:EXAMPLES]})
    return out, false_profiles


# --------------------------------------------------------------------------
# 3. reference


def run_reference(profiles):
    res = []
    t = 0.0
    for p in profiles:
        t0 = time.perf_counter()
        r = reference.detect(p, DEGREE, POLY, 1.0, REF_LEN_CHECK)
        t += time.perf_counter() - t0
        res.append(r)
    return res, t / max(len(profiles), 1)


def run_c_on_cases(profiles, out_dir: Path, bench_bin: Path):
    """The C detector's mean time per profile on the reference's cases, in
    C (plim-bench det, which times each length apart: the cases in files of
    at most 64 lengths each); ns, or None with the reason."""
    by_n = {}
    for p in profiles:
        by_n.setdefault(len(p), []).append(p)
    lengths = sorted(by_n)
    total_ns, count = 0.0, 0
    for g in range(0, len(lengths), 64):
        path = out_dir / "det_ref_cases.txt"
        with open(path, "w") as f:
            f.write("# the reference's accuracy cases, some of their lengths\n")
            for n in lengths[g:g + 64]:
                for p in by_n[n]:
                    f.write(" ".join(map(str, p.tolist())) + "\n")
        info = plim_bench_table({"rows": [], "error": None, "header": []}, bench_bin,
                                ["det", str(path)], 300, ["det_ns", "sum_ns", "ratio", "valid_frac"])
        if info["error"]:
            return None, info["error"]
        for r in info["rows"]:
            total_ns += r["det_ns"] * r["profiles"]
            count += r["profiles"]
    if count != len(profiles):
        return None, f"plim-bench det timed {count} of {len(profiles)} cases"
    return total_ns / count, ""


# --------------------------------------------------------------------------
# 4. speed (plim-bench det)


def prior_line(scene) -> str:
    p = prior_of(scene)
    return f"{p['lo_bits']:.6f} {p['hi_bits']:.6f} {p['ppb']:.6f} {int(p['reverse'])}\n"


def run_speed(seed: int, out_dir: Path, bench_bin: Path):
    path = out_dir / "det_profiles.txt"
    with open(path, "w") as f, open(out_dir / "det_priors.txt", "w") as g, \
            open(out_dir / "det_profiles_1024.txt", "w") as f1, \
            open(out_dir / "det_priors_1024.txt", "w") as g1:
        f.write(f"# {SPEED_PER_SIZE} typical envelope profiles at each N in {SPEED_SIZES}, "
                f"rng [seed={seed}, 3, N, j], sample_scene(rng, n=N)\n")
        g.write(f"# the tracking window of each profile of {path.name}: LO HI PPB REVERSE\n")
        for n in SPEED_SIZES:
            for j in range(SPEED_PER_SIZE):
                rng = np.random.default_rng([seed, 3, n, j])
                scene = render.sample_scene(rng, n=n)
                prof = " ".join(map(str, render.render_profile(scene, rng).tolist())) + "\n"
                f.write(prof)
                g.write(prior_line(scene))
                if n == 1024:
                    f1.write(prof)
                    g1.write(prior_line(scene))
    info = {"profiles_file": str(path), "binary": str(bench_bin), "rows": [], "error": None,
            "header": []}
    return plim_bench_table(info, bench_bin, ["det", str(path)], 300,
                            ["det_ns", "sum_ns", "ratio", "valid_frac"])


def run_track_speed(out_dir: Path, bench_bin: Path):
    """plim-bench track: cold and tracked ns per profile at each N."""
    info = {"rows": [], "error": None, "header": []}
    return plim_bench_table(info, bench_bin, ["track", str(out_dir / "det_profiles.txt"),
                                              str(out_dir / "det_priors.txt")], 600,
                            ["cold_ns", "track_ns", "ratio", "valid_cold", "valid_track"])


def plim_bench_table(info: dict, bench_bin: Path, args, timeout: int, columns):
    """Run plim-bench ARGS and add its table to info: "#" lines to
    info["header"], each row (N, profiles, then `columns`, floats) to
    info["rows"]; a failure to info["error"]."""
    what = f"plim-bench {args[0]}"
    if not bench_bin.exists():
        info["error"] = f"{bench_bin} not found (run make firmware)"
        return info
    try:
        p = subprocess.run([str(bench_bin), *args], capture_output=True, text=True,
                           timeout=timeout)
    except (OSError, subprocess.SubprocessError) as e:
        info["error"] = f"{what}: {e}"
        return info
    if p.returncode != 0:
        info["error"] = f"{what} exited {p.returncode}: {p.stderr.strip()}"
        return info
    for line in p.stdout.splitlines():
        if line.startswith("#"):
            info["header"].append(line[1:].strip())
            continue
        f = line.split()
        if not f or f[0] == "N":
            continue
        row = {"n": int(f[0]), "profiles": int(f[1])}
        row.update((k, float(f[2 + i])) for i, k in enumerate(columns))
        info["rows"].append(row)
    return info


def callgrind_inclusive(out_file: Path, symbol: str):
    """Inclusive instructions of `symbol` in a callgrind output file."""
    p = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out_file)],
                       capture_output=True, text=True, timeout=120)
    for line in p.stdout.splitlines():
        f = line.split()
        if len(f) >= 2 and f[-2].endswith(":" + symbol) or (f and f[-1].endswith(":" + symbol)):
            return int(f[0].replace(",", ""))
    return None


def run_track_instructions(out_dir: Path, bench_bin: Path):
    """Instructions per profile at N = 1024, cold and tracked: callgrind on
    `plim-bench track --once`, counting inside each call (its inclusive
    instructions, collected only there)."""
    info = {"error": None, "profiles": SPEED_PER_SIZE}
    if shutil.which("valgrind") is None:
        subprocess.run([str(REPO / "tools" / "install-deps.sh"), "valgrind"],
                       capture_output=True, text=True)
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        info["error"] = "valgrind is not installed (apt-get install valgrind, as root)"
        return info
    if not bench_bin.exists():
        info["error"] = f"{bench_bin} not found (run make firmware)"
        return info
    for name, symbol in (("cold", "bench_cold_call"), ("tracked", "bench_track_call")):
        out = out_dir / f"callgrind_{name}.out"
        cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
               f"--toggle-collect={symbol}", str(bench_bin), "track", "--once",
               str(out_dir / "det_profiles_1024.txt"), str(out_dir / "det_priors_1024.txt")]
        info["command"] = ("valgrind --tool=callgrind --callgrind-out-file=OUT "
                           "--toggle-collect=SYMBOL " + " ".join(cmd[4:]))
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
        except (OSError, subprocess.SubprocessError) as e:
            info["error"] = f"valgrind: {e}"
            return info
        if p.returncode != 0:
            info["error"] = f"valgrind exited {p.returncode}: {p.stderr.strip()[-300:]}"
            return info
        total = callgrind_inclusive(out, symbol)
        if total is None:
            info["error"] = f"no {symbol} in {out}"
            return info
        info[name] = total / SPEED_PER_SIZE
    info["ratio"] = info["tracked"] / info["cold"]
    return info


# --------------------------------------------------------------------------
# report


def check_goals(c_overall, false_total, speed, track=None, ref=None):
    checks = []

    def add(name, value, ok, goal):
        checks.append({"goal": name, "target": goal, "value": value, "ok": bool(ok)})

    add("no wrong reading (C detector)", c_overall["wrong"], c_overall["wrong"] <= GOALS["wrong"],
        "0")
    add("availability >= 99 %", c_overall["valid_pct"],
        c_overall["valid_pct"] is not None and c_overall["valid_pct"] >= GOALS["valid_pct"],
        ">= 99 %")
    rms, p99 = c_overall["rms_bits"], c_overall["p99_bits"]
    add("RMS error <= 0.01 bit", rms, rms is not None and rms <= GOALS["rms_bits"], "<= 0.01 bit")
    add("p99 error <= 0.04 bit", p99, p99 is not None and p99 <= GOALS["p99_bits"], "<= 0.04 bit")
    add("no false valid reading", false_total, false_total <= GOALS["false_valid"], "0")
    row = next((r for r in speed["rows"] if r["n"] == 1024), None)
    add("<= 5000 ns per 1024-sample profile (plim-bench det)",
        row["det_ns"] if row else None, row is not None and row["det_ns"] <= GOALS["det_ns_1024"],
        "<= 5000 ns")
    add("within 30x of a summing pass at N = 1024", row["ratio"] if row else None,
        row is not None and row["ratio"] <= GOALS["ratio_1024"], "<= 30x")
    # the lean cold path's goals (docs/detector.md, "The cold path in fewer
    # instructions"; its Cortex-M7 instruction goal is make size's)
    add("lean cold path: <= 8000 ns per 1024-sample profile (plim-bench det)",
        row["det_ns"] if row else None, row is not None and row["det_ns"] <= GOALS["lean_ns_1024"],
        "<= 8000 ns")
    add("lean cold path: within 25x of a summing pass at N = 1024", row["ratio"] if row else None,
        row is not None and row["ratio"] <= GOALS["lean_ratio_1024"], "<= 25x")
    if ref is not None:
        add("lean cold path: >= 100x faster than the numpy reference (its cases, "
            "plim-bench det)", ref.get("speedup"),
            ref.get("speedup") is not None and ref["speedup"] >= GOALS["ref_speedup"], ">= 100x")
    if track is not None:
        w = track["overall"]["wrong"]
        add("no wrong tracked reading", w, w <= GOALS["track_wrong"], "0")
        # the cost of a tracked frame is a goal of tools/bench_tracking.py, on
        # a trajectory through the device layer (the fast path from the last
        # frame's grid); here every profile is a stranger with a prior, the
        # tracked pipeline's cost, reported below and not a goal
        both = next(r for r in track["sigma"] if r["kind"] == "all" and r["mode"] == "both")
        lo, hi = GOALS["sigma2"]
        add("|error| <= 2 sigma, valid readings (cold and tracked)", both["within2"],
            both["within2"] is not None and lo <= both["within2"] <= hi, "93..97 %")
        add("|error| <= 3 sigma, valid readings (cold and tracked)", both["within3"],
            both["within3"] is not None and both["within3"] >= GOALS["sigma3"], ">= 99.5 %")
    return checks


def goal_value(g) -> str:
    v = g["value"]
    if v is None:
        return "-"
    t = g["target"]
    if t.endswith("%"):
        return f"{v:.2f} %"
    if t.endswith("ns"):
        return f"{v:.0f} ns"
    if t.endswith("0.25x"):
        return f"{v:.3f}x"
    if t.endswith("x"):
        return f"{v:.1f}x"
    if t.endswith("bit"):
        return f"{v:.4f} bit"
    return str(v)


def overall_rows(label, s):
    return [label, s["cases"], fmt(s["valid_pct"], pct=True), s["wrong"], fmt(s["rms_bits"]),
            fmt(s["p99_bits"]), fmt(s["max_bits"])]


def write_markdown(rep) -> str:
    a = rep["accuracy"]
    L = []
    L.append("# Detector benchmark")
    L.append("")
    L.append(f"Command: `{rep['command']}`")
    L.append("")
    L.append(f"{rep['date']}, git `{rep['git']}`, {rep['host']}, wall time "
             f"{rep['wall_s']:.1f} s. Seed {rep['seed']}"
             f"{'' if rep.get('max_false_log2') is None else '; max_false_log2 ' + format(rep['max_false_log2'], 'g')}"
             f"; library `{rep['lib']}` "
             f"({rep['lib_at_load']}); `plim-bench` ({rep['speed'].get('binary_id')}).")
    L.append("")
    if rep["lib_at_load"] != rep["lib_at_end"]:
        L.append(f"**Warning:** the library was rebuilt during the run (now "
                 f"{rep['lib_at_end']}): sections 1-2 measured the build loaded at the start, "
                 "section 3 whatever `plim-bench` was then.")
        L.append("")
    L.append("## Goals")
    L.append("")
    L.append(md_table(["goal", "target", "measured", ""],
                      [[g["goal"], g["target"], goal_value(g),
                        "pass" if g["ok"] else "**FAIL**"] for g in rep["goals"]]))
    L.append("")
    L.append(f"## 1. Accuracy over the docs/conventions.md section 4 envelope ({a['overall']['cases']} cases): "
             "C detector and reference")
    L.append("")
    L.append("Error = detected - true position, bits, wrapped into (-period/2, period/2]. "
             f"Wrong = valid with |error| > {WRONG_BITS} bit. RMS, p99 and max are over the "
             "valid readings that are not wrong.")
    L.append("")
    hdr = ["detector", "cases", "valid", "wrong", "RMS bits", "p99 bits", "max bits"]
    r = rep["reference"]
    rows = [overall_rows("C detector (libplim)", a["overall"])]
    if r["overall_c_same_cases"]["cases"] != a["overall"]["cases"]:
        rows.append(overall_rows(f"C detector, first {r['overall']['cases']} cases",
                                 r["overall_c_same_cases"]))
    rows.append(overall_rows(f"reference (report's method, len_check {REF_LEN_CHECK})",
                             r["overall"]))
    L.append(md_table(hdr, rows))
    L.append("")
    L.append(f"Mean time per profile, Python `time.perf_counter` around each call: C detector "
             f"{a['mean_call_us']:.1f} us (through ctypes, call overhead included; the pure C "
             f"speed is in section 3), reference {r['mean_call_us']:.1f} us.")
    if r.get("c_mean_ns"):
        L.append(f"The C detector in C on the reference's {r['overall']['cases']} cases "
                 f"(`plim-bench det`, best of 5 runs, each length timed apart): "
                 f"{r['c_mean_ns'] / 1000:.1f} us per profile, **{r['speedup']:.1f}x** faster "
                 "than the reference.")
    elif r.get("c_note"):
        L.append(f"The C detector on the reference's cases: not timed ({r['c_note']}).")
    L.append("")
    L.append("Invalid readings by status:")
    L.append("")
    inv = a["overall"]["cases"] - a["overall"]["valid"]
    L.append(md_table(["status", "C detector", "share of cases", "reference"],
                      [[k, v, f"{100.0 * v / a['overall']['cases']:.2f} %",
                        r["invalid_statuses"].get(k, 0)]
                       for k, v in a["invalid_statuses"].items()]
                      + [[k, 0, "0.00 %", v] for k, v in r["invalid_statuses"].items()
                         if k not in a["invalid_statuses"]]
                      + [["total", inv, f"{100.0 * inv / max(a['overall']['cases'], 1):.2f} %",
                          r["overall"]["cases"] - r["overall"]["valid"]]]))
    if "not_found_weak" in a and a["invalid_statuses"].get("not_found"):
        nf = a["invalid_statuses"]["not_found"]
        L.append("")
        L.append(f"Of the C detector's {nf} not_found readings, {a['not_found_weak']} decoded an "
                 f"offset that agreed with the bits better than chance (false_log2 < 0) but "
                 f"failed the integrity limit, the error fraction or the erasure limit, and "
                 f"{nf - a['not_found_weak']} found no such offset (false_log2 = 0).")
    L.append("")
    if a["wrong_examples"]:
        L.append(f"Wrong readings (C detector, first {EXAMPLES}; profiles in "
                 f"`{rep['replay_file']}`):")
        L.append("")
        L.append(md_table(["case", "error bits", "status", "bits", "errors", "false_log2",
                           "scene"],
                          [[w["case"], f"{w['error_bits']:.3f}", w["status"], w["bits"],
                            w["errors"], f"{w['false_log2']:.1f}", w["scene_brief"]]
                           for w in a["wrong_examples"]]))
        L.append("")
    if a["largest_good"]:
        L.append("Largest errors among the valid readings that are not wrong (C detector):")
        L.append("")
        L.append(md_table(["case", "error bits", "bits", "errors", "resid bits", "scene"],
                          [[w["case"], f"{w['error_bits']:.3f}", w["bits"], w["errors"],
                            f"{w['resid_bits']:.3f}", w["scene_brief"]]
                           for w in a["largest_good"]]))
        L.append("")
    L.append("### By condition (C detector)")
    L.append("")
    L.append("Bins: quartiles of the sample for continuous parameters (`[lo, hi)`), "
             "fixed for N, bits in view and rows, one per value otherwise.")
    L.append("")
    for p in a["breakdown"]:
        L.append(f"**{p['label']}** (`{p['param']}`)")
        L.append("")
        L.append(md_table(["bin", "cases", "valid", "wrong", "RMS bits", "p99 bits", "max bits"],
                          [[b["bin"], b["cases"], fmt(b["valid_pct"], pct=True), b["wrong"],
                            fmt(b["rms_bits"]), fmt(b["p99_bits"]), fmt(b["max_bits"])]
                           for b in p["bins"]]))
        L.append("")
    d = rep["distractors"]
    L.append(f"## 2. False readings ({sum(k['profiles'] for k in d)} profiles without the "
             "configured tape)")
    L.append("")
    L.append("Kinds: render.DISTRACTOR_KINDS (N uniform in 128..4096); `other_id`: family 16 "
             f"tapes of other IDs (excluding ID 0 and its reciprocal 0x{reciprocal(POLY, DEGREE):X}, "
             "which is the ID 0 tape read reversed); `marker`: the report's marker families "
             "7-10, random ID, N and pixels per bit as the renderer narrows them.")
    L.append("")
    L.append(md_table(["kind", "profiles", "false valid", "slowest call", "statuses"],
                      [[k["kind"], k["profiles"], k["false_valid"],
                        f"{k['slowest_us']:.0f} us (N = {k['slowest_n']})",
                        ", ".join(f"{s} {c}" for s, c in k["statuses"].items())] for k in d]
                      + [["total", sum(k["profiles"] for k in d),
                          sum(k["false_valid"] for k in d),
                          f"{max(k['slowest_us'] for k in d):.0f} us", ""]]))
    L.append("")
    L.append(f"Slowest call: the {SLOW_KEEP} slowest profiles of each kind timed again, "
             f"{SLOW_REPEAT} times each, from Python (`time.perf_counter`, ctypes overhead "
             "included); the slowest of their best times.")
    L.append("")
    ex = [(k["kind"], e) for k in d for e in k["examples"]]
    if ex:
        L.append("False valid readings (first per kind):")
        L.append("")
        L.append(md_table(["kind", "j", "N", "read at", "bits", "errors", "false_log2",
                           "margin"],
                          [[kind, e["j"], e["n"], f"{e['position_bits']:.2f}", e["bits"],
                            e["errors"], f"{e['false_log2']:.1f}", e["margin"]]
                           for kind, e in ex[:3 * EXAMPLES]]))
        L.append("")
    s = rep["speed"]
    L.append("## 3. Speed (`plim-bench det`)")
    L.append("")
    if s["error"]:
        L.append(f"**not measured**: {s['error']}")
    else:
        for h in s["header"]:
            L.append(f"    {h}")
        L.append("")
        L.append(md_table(["N", "profiles", "detector ns/profile", "summing pass ns/profile",
                           "ratio", "valid"],
                          [[x["n"], x["profiles"], f"{x['det_ns']:.0f}", f"{x['sum_ns']:.0f}",
                            f"{x['ratio']:.1f}", f"{100.0 * x['valid_frac']:.1f} %"]
                           for x in s["rows"]]))
    L.append("")
    write_tracking(L, rep)
    return "\n".join(L)


def write_tracking(L, rep):
    t = rep["tracking"]
    a = rep["accuracy"]
    L.append(f"## 4. Tracking: decoding against a prior (window of +-{t['window_bits']:g} bits "
             "around the truth)")
    L.append("")
    L.append("Every accuracy case again through `plim_det_run_prior()`: the range truth "
             f"+-{t['window_bits']:g} bits, the truth's direction, the scene's pixels per bit as "
             "the pitch hint. Candidates counted by the bound: "
             f"{', '.join(map(str, t['candidates']))}.")
    L.append("")
    hdr = ["", "cases", "valid", "wrong", "RMS bits", "p99 bits", "max bits"]
    L.append(md_table(hdr, [
        overall_rows("cold, all cases", a["overall"]),
        overall_rows("tracked, all cases", t["overall"]),
        overall_rows("cold, 32..63 bits with dirt", t["cold_small_dirty"]),
        overall_rows("tracked, 32..63 bits with dirt", t["small_dirty"]),
        overall_rows("cold, cases valid both ways", t["cold_common"]),
        overall_rows("tracked, cases valid both ways", t["tracked_common"])]))
    L.append("")
    L.append(f"Valid cold but not tracked: {len(t['lost'])} cases"
             + (f" ({', '.join(map(str, t['lost'][:20]))})" if t["lost"] else "") + ". "
             "Invalid tracked readings by status: "
             + (", ".join(f"{k} {v}" for k, v in t["invalid_statuses"].items()) or "none") + ".")
    L.append("")
    ins = t["instructions"]
    L.append("Cost of the tracked pipeline (one profile with a prior, no last frame's grid: not "
             "the device layer's tracked frame, whose goal is tools/bench_tracking.py's) against "
             "a cold one, the speed profiles of section 3:")
    L.append("")
    if ins.get("error"):
        L.append(f"- instructions: **not measured**: {ins['error']}")
    else:
        L.append(f"- instructions per profile at N = 1024 (callgrind, {ins['profiles']} profiles, "
                 f"each call counted inside itself): cold {ins['cold']:,.0f}, tracked "
                 f"{ins['tracked']:,.0f}, ratio **{ins['ratio']:.3f}** "
                 f"(`{ins['command']}`, SYMBOL bench_cold_call or bench_track_call)")
    sp = t["speed"]
    if sp["error"]:
        L.append(f"- time: **not measured**: {sp['error']}")
    else:
        L.append("- time (`plim-bench track`, best of 5 x 5 runs, cold and tracked alternating):")
        L.append("")
        L.append(md_table(["N", "profiles", "cold ns/profile", "tracked ns/profile", "ratio",
                           "valid cold", "valid tracked"],
                          [[x["n"], x["profiles"], f"{x['cold_ns']:.0f}", f"{x['track_ns']:.0f}",
                            f"{x['ratio']:.3f}", f"{100.0 * x['valid_cold']:.1f} %",
                            f"{100.0 * x['valid_track']:.1f} %"] for x in sp["rows"]]))
    L.append("")
    L.append("### sigma: the reading's standard uncertainty against the truth")
    L.append("")
    L.append("Share of the valid readings with |error| within 1, 2 and 3 sigma_q16 "
             "(a Gaussian: 68.3, 95.4, 99.7 %).")
    L.append("")
    L.append(md_table(["kind of view", "readings", "mode", "1 sigma", "2 sigma", "3 sigma"],
                      [[r["kind"], r["readings"], r["mode"], fmt(r["within1"], pct=True),
                        fmt(r["within2"], pct=True), fmt(r["within3"], pct=True)]
                       for r in t["sigma"]]))
    L.append("")


# --------------------------------------------------------------------------


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=None, help="accuracy cases (default 2000)")
    ap.add_argument("--distractors", type=int, default=None,
                    help="false-reading profiles (default 10000)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default="build/bench", help="output directory")
    ap.add_argument("--quick", action="store_true",
                    help="300 cases, 1000 distractors, reference on the first 500 cases")
    ap.add_argument("--max-false-log2", type=float, default=None, metavar="L",
                    help="the detector's integrity limit, log2 (default: the detector's, -14)")
    ap.add_argument("--bench-bin", default=str(REPO / "build" / "bin" / "plim-bench"),
                    help="plim-bench binary for the speed part")
    a = ap.parse_args(argv)
    if a.cases is None:
        a.cases = 300 if a.quick else 2000
    if a.distractors is None:
        a.distractors = 1000 if a.quick else 10000
    if a.cases < 1 or a.distractors < 0 or a.seed < 0:
        ap.error("--cases must be >= 1, --distractors and --seed >= 0")
    if a.max_false_log2 is not None and not -1000.0 <= a.max_false_log2 <= 0.0:
        ap.error(f"--max-false-log2 must lie in [-1000, 0] (got {a.max_false_log2})")
    return a


def command_line(argv) -> str:
    py = sys.executable
    try:
        if Path(py).absolute().is_relative_to(Path.cwd()):
            py = os.path.relpath(py)
    except (ValueError, AttributeError):
        pass
    script = sys.argv[0] if argv is None else "tools/bench_detector.py"
    args = sys.argv[1:] if argv is None else list(argv)
    return " ".join(shlex.quote(x) for x in [py, script] + args)


def main(argv=None) -> int:
    a = parse_args(argv)
    t_start = time.perf_counter()
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    lib = native.Library()
    lib_at_load = file_id(lib.path)
    limits = {} if a.max_false_log2 is None else {
        "max_false_log2_q16": int(round(a.max_false_log2 * 65536))}
    det = native.Detector(lib, degree=DEGREE, poly=POLY, **limits)

    # 1. accuracy
    scenes, profiles, results, c_call = run_accuracy(det, a.seed, a.cases)
    valid, err = errors_of(scenes, results)
    overall = summary(valid, err)
    wrong_idx = [i for i in range(a.cases) if valid[i] and abs(err[i]) > WRONG_BITS]
    wrong_examples = []
    for i in wrong_idx[:EXAMPLES]:
        r = results[i]
        wrong_examples.append({
            "case": i, "error_bits": float(err[i]), "detected_bits": r["position_bits"],
            "truth_bits": scenes[i].position_bits, "status": r["status"], "bits": r["bits"],
            "errors": r["errors"], "false_log2": r.get("false_log2", float("nan")),
            "margin": r.get("margin"),
            "direction": r["direction"], "true_direction": scenes[i].truth()["direction"],
            "scene_brief": scene_brief(scenes[i]), "scene": scenes[i].to_json()})
    good_idx = [i for i in range(a.cases) if valid[i] and abs(err[i]) <= WRONG_BITS]
    good_idx.sort(key=lambda i: -abs(err[i]))
    largest_good = [{
        "case": i, "error_bits": float(err[i]), "bits": results[i]["bits"],
        "errors": results[i]["errors"],
        "resid_bits": results[i].get("resid_bits", float("nan")),
        "scene_brief": scene_brief(scenes[i]), "scene": scenes[i].to_json()}
        for i in good_idx[:10]]
    accuracy = {
        "overall": overall,
        "mean_call_us": c_call * 1e6,
        "invalid_statuses": status_table(results),
        # not_found: an offset was decoded but its evidence fell short of the
        # integrity limit (false_log2 < 0), or no offset came near (= 0)
        "not_found_weak": int(sum(1 for r in results if not r["valid"]
                                  and r["status"] == "not_found" and r.get("false_log2", 0.0) < 0)),
        "direction_wrong": int(sum(1 for s, r in zip(scenes, results)
                                   if r["valid"] and r["direction"] != s.truth()["direction"])),
        "wrong_examples": wrong_examples,
        "largest_good": largest_good,
        # per case: [valid, status, error bits or null], to diff two runs
        "per_case": [[bool(r["valid"]), r["status"],
                      None if not r["valid"] else round(float(e), 5)]
                     for r, e in zip(results, err)],
        "breakdown": breakdown(scenes, valid, err),
    }

    # 5. tracking, accuracy part: the same cases against a window around the truth
    t_results, t_call = run_tracked(det, scenes, profiles)
    t_valid, t_err = errors_of(scenes, t_results)
    sd = np.array([small_dirty(sc) for sc in scenes])
    both = valid & t_valid
    tracking = {
        "window_bits": TRACK_HALF,
        "overall": summary(t_valid, t_err),
        "cold_small_dirty": summary(valid[sd], err[sd]),
        "small_dirty": summary(t_valid[sd], t_err[sd]),
        "cold_common": summary(valid[both], err[both]),
        "tracked_common": summary(t_valid[both], t_err[both]),
        "lost": [i for i in range(a.cases) if valid[i] and not t_valid[i]],
        "invalid_statuses": status_table(t_results),
        "candidates": sorted({int(r["candidates"]) for r in t_results}),
        "mean_call_us": t_call * 1e6,
        "per_case": [[bool(r["valid"]), r["status"],
                      None if not r["valid"] else round(float(e), 5)]
                     for r, e in zip(t_results, t_err)],
        "sigma": sigma_table(scenes, results, t_results),
    }

    # 2. false readings
    distractors, false_profiles = run_distractors(det, a.seed, a.distractors)
    false_total = sum(k["false_valid"] for k in distractors)

    # 3. reference
    nref = min(500, a.cases) if a.quick else a.cases
    ref_results, ref_call = run_reference(profiles[:nref])
    rvalid, rerr = errors_of(scenes[:nref], ref_results)
    ref = {
        "len_check": REF_LEN_CHECK,
        "overall": summary(rvalid, rerr),
        "overall_c_same_cases": summary(valid[:nref], err[:nref]),
        "mean_call_us": ref_call * 1e6,
        "invalid_statuses": status_table(ref_results),
    }
    ref["c_mean_ns"], ref["c_note"] = run_c_on_cases(profiles[:nref], out_dir,
                                                     Path(a.bench_bin))
    ref["speedup"] = (ref_call * 1e9 / ref["c_mean_ns"] if ref["c_mean_ns"] else None)

    # 4. speed
    speed = run_speed(a.seed, out_dir, Path(a.bench_bin))
    speed["binary_id"] = file_id(a.bench_bin)
    tracking["speed"] = run_track_speed(out_dir, Path(a.bench_bin))
    tracking["instructions"] = run_track_instructions(out_dir, Path(a.bench_bin))
    lib_at_end = file_id(lib.path)

    # replay file: the profiles behind wrong and false readings, docs/conventions.md section 3 text
    replay = out_dir / "detector_failures.txt"
    with open(replay, "w") as f:
        f.write("# profiles behind wrong readings, the largest errors and false valid "
                "readings (plim-detect reads this file)\n")
        for i in wrong_idx[:EXAMPLES]:
            f.write(f"# accuracy case {i} (rng [{a.seed}, 1, {i}]): error {err[i]:.3f} bits, "
                    f"{scene_brief(scenes[i])}\n")
            f.write(" ".join(map(str, profiles[i].tolist())) + "\n")
        for w in largest_good[:5]:
            i = w["case"]
            f.write(f"# accuracy case {i} (rng [{a.seed}, 1, {i}]): largest good error "
                    f"{err[i]:.3f} bits, {scene_brief(scenes[i])}\n")
            f.write(" ".join(map(str, profiles[i].tolist())) + "\n")
        for label, prof in false_profiles:
            f.write(f"# {label}\n")
            f.write(" ".join(map(str, prof.tolist())) + "\n")

    goals = check_goals(overall, false_total, speed, tracking, ref)
    rep = {
        "command": command_line(argv),
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "git": git_state(),
        "host": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "lib": str(lib.path),
        "lib_at_load": lib_at_load,
        "lib_at_end": lib_at_end,
        "seed": a.seed,
        "max_false_log2": a.max_false_log2,
        "quick": a.quick,
        "reproduce": {
            "accuracy_case_i": "rng = np.random.default_rng([seed, 1, i]); "
                               "scene = render.sample_scene(rng); "
                               "profile = render.render_profile(scene, rng)",
            "distractor": "rng = np.random.default_rng([seed, 2, kind_index, j]) "
                          "(see make_distractor)",
            "speed": "rng = np.random.default_rng([seed, 3, N, j]); "
                     "scene = render.sample_scene(rng, n=N)",
        },
        "goals_target": GOALS,
        "goals": goals,
        "accuracy": accuracy,
        "distractors": distractors,
        "false_valid_total": false_total,
        "reference": ref,
        "speed": speed,
        "tracking": tracking,
        "replay_file": str(replay),
    }
    rep["wall_s"] = time.perf_counter() - t_start
    md = write_markdown(rep)
    with open(out_dir / "detector.json", "w") as f:
        json.dump(rep, f, indent=1, default=float)
        f.write("\n")
    with open(out_dir / "detector.md", "w") as f:
        f.write(md + "\n")
    print(md)
    failed = [g for g in goals if not g["ok"]]
    for g in failed:
        print(f"bench_detector: goal failed: {g['goal']} (measured {g['value']})")
    if not failed:
        print("bench_detector: all goals hold")
    sys.stdout.flush()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
