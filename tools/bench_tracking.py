#!/usr/bin/env python3
"""Tracking benchmark: the firmware on sequences of frames over the motion
envelope of docs/conventions.md section 8.

    .venv/bin/python tools/bench_tracking.py [--per-scenario 20] [--frames 500]
                                             [--seed 1] [--jobs J] [--out build/bench]
                                             [--detect BIN] [--quick]

Every trajectory scenario of plim.trajectory (smooth, fast, slow_rate,
fast_rate, dirty, gap, kidnap, foreign, drops, overspeed), --per-scenario
seeded trajectories each (default 20: 200 trajectories of 500 frames,
100,000 frames), rendered in worker processes (--jobs, default min(2, CPUs))
and read by the firmware's own program, build/bin/plim-detect: with --track
(the tracked column, docs/conventions.md section 8.4) and plain (the cold
column: every profile on its own). The same code as `plim verify
--trajectories` (plim.verify.run_trajectories), without the plots.

Figures (OUT/tracking.json and OUT/tracking.md, the Markdown also on
standard output), per scenario, overall and over the envelope (all but
overspeed): valid readings after the first valid one, tracked and cold;
wrong readings (a valid reading more than 0.5 bit from every right
coordinate, plim.trajectory); re-acquisition after a kidnap (frames from the
first right cold reading to the first right tracked one); sigma calibration
(valid tracked readings with |error| <= 1, 2, 3 sigma_um); jumps, at faults
and elsewhere. When plim-detect has no --track, the tracked figures are not
measured and say so.

Cost of a tracked frame (device layer, fast path included) against a cold
one, on one trajectory (smooth, seed 1, 200 frames): instructions inside
plim_measure_profile() per frame by callgrind (valgrind, installed when
missing), `plim-detect --track` against plain `plim-detect`; and time by
`plim-bench traj` (tracking on and off alternating, best of 25 passes).

Goals (exit status): no wrong reading, tracked or cold, in any scenario;
re-acquisition within 2 frames; 93..97 % within 2 sigma and >= 99.5 %
within 3 sigma (envelope); a tracked frame at most 1/4 of a cold one in
instructions and in time. Exit status 0 when every goal holds, 1 when one
does not or cannot be measured (each printed), 2 for bad options.

Trajectory k of scenario S is `plim render --trajectory S --seed SEED+k
--count FRAMES`.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import List

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from plim import trajectory as tj  # noqa: E402
from plim import verify as vf  # noqa: E402  (one definition of every figure)
from plim.errors import PlimError  # noqa: E402


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="bench_tracking.py",
                                 description=__doc__.split("\n\n")[2],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--per-scenario", type=int, default=20,
                    help="trajectories per scenario (default 20)")
    ap.add_argument("--frames", type=int, default=500, help="frames per trajectory (default 500)")
    ap.add_argument("--seed", type=int, default=1, help="first seed (default 1)")
    ap.add_argument("--jobs", type=int, default=None, help="worker processes (default min(2, CPUs))")
    ap.add_argument("--out", default=str(REPO / "build" / "bench"),
                    help="output directory (default build/bench)")
    ap.add_argument("--detect", default=None, help="the detector program "
                                                   "(default build/bin/plim-detect)")
    ap.add_argument("--quick", action="store_true",
                    help="2 trajectories per scenario of 200 frames (a smoke run)")
    a = ap.parse_args(argv)
    if a.quick:
        a.per_scenario, a.frames = 2, 200
    if not 1 <= a.per_scenario <= 1000:
        ap.error(f"--per-scenario must be in 1..1000 (got {a.per_scenario})")
    if not tj.MIN_FRAMES <= a.frames <= 100000:
        ap.error(f"--frames must be in {tj.MIN_FRAMES}..100000 (got {a.frames})")
    if a.seed < 0:
        ap.error(f"--seed must be 0 or more (got {a.seed})")
    a.jobs = a.jobs if a.jobs is not None else max(1, min(2, os.cpu_count() or 1))
    if not 1 <= a.jobs <= 256:
        ap.error(f"--jobs must be in 1..256 (got {a.jobs})")
    if a.detect is not None and not Path(a.detect).is_file():
        ap.error(f"--detect {a.detect}: no such file")
    return a


COST_GOAL = 0.25  # tracked / cold, instructions and time, at most


def cost_goals(out_dir: Path, binary: str) -> List[dict]:
    """The cost goals on smooth seed 1 (200 frames): instructions per frame
    through plim_measure_profile() by callgrind, tracked against cold, and
    the time ratio of plim-bench traj; each a goal row, with a note when it
    cannot be measured."""
    path = out_dir / "cost_smooth1.txt"
    with open(path, "w") as f:
        tj.make("smooth", 1, 200).write(f)
    scope = "smooth seed 1, 200 frames"
    rows = []
    ins, note = None, ""
    if shutil.which("valgrind") is None:
        subprocess.run([str(REPO / "tools" / "install-deps.sh"), "valgrind"],
                       capture_output=True, text=True)
    if shutil.which("valgrind") is None:
        note = "valgrind is not installed (apt-get install valgrind, as root)"
    else:
        per = {}
        for name, args in (("tracked", ["--track"]), ("cold", [])):
            out = out_dir / f"callgrind_traj_{name}.out"
            cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                   "--toggle-collect=plim_measure_profile", binary, *args, str(path)]
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
            total = None
            if p.returncode == 0:
                for line in out.read_text().splitlines():
                    if line.startswith("summary:") or line.startswith("totals:"):
                        total = int(line.split()[1])
            if total is None:
                note = f"callgrind of {' '.join(cmd[4:])}: exit {p.returncode}"
                break
            per[name] = total / 200
        if len(per) == 2:
            ins = round(per["tracked"] / per["cold"], 3)
            note = (f"{per['tracked'] / 1000:.1f} k / {per['cold'] / 1000:.1f} k per frame "
                    "(valgrind --tool=callgrind --toggle-collect=plim_measure_profile "
                    "plim-detect [--track])")
    rows.append({"scope": scope, "goal": f"tracked / cold instructions <= {COST_GOAL}",
                 "value": ins, "ok": ins is not None and ins <= COST_GOAL, "note": note})
    bench = REPO / "build" / "bin" / "plim-bench"
    ratio, note = None, f"{bench} not found (run make firmware)"
    if bench.exists():
        p = subprocess.run([str(bench), "traj", str(path)], capture_output=True, text=True,
                           timeout=900)
        last = p.stdout.strip().splitlines()[-1].split() if p.stdout.strip() else []
        if p.returncode == 0 and len(last) >= 4:
            ratio = float(last[3])
            note = f"{int(last[2]) / 1000:.1f} / {int(last[1]) / 1000:.1f} us per frame (plim-bench traj)"
        else:
            note = f"plim-bench traj: exit {p.returncode}"
    rows.append({"scope": scope, "goal": f"tracked / cold time <= {COST_GOAL}",
                 "value": ratio, "ok": ratio is not None and ratio <= COST_GOAL, "note": note})
    return rows


def md(summ: dict) -> str:
    caps = summ["detector"]
    L = ["# Tracking benchmark: the firmware on sequences of frames", "",
         f"Command: `{summ['command']}`; {summ['date']}; git {summ['git']}; "
         f"{caps['binary']} ({caps.get('version', '?')}, {caps['binary_id']}); {summ['host']}.",
         "",
         f"{summ['trajectories']} trajectories ({summ['per_scenario']} per scenario, "
         f"{summ['frames']} frames each, seeds {summ['seed']}..{summ['seed'] + summ['per_scenario'] - 1}), "
         f"{summ['frames_total']} frames in {summ['wall_s']:.1f} s with {summ['jobs']} "
         "processes.", "",
         "Tracked column: " + (caps["track_note"] if caps["track"] else
                               f"NOT AVAILABLE, {caps['track_note']}: its figures and goals "
                               "are not measured.")
         + " Cold column: plain plim-detect; " + caps["t_note"] + ".", "",
         "## Goals", "",
         "PASS: every goal holds." if summ["ok"] else "FAIL: some goals do not hold.", ""]
    L += [vf.render_blocks([("table", vf.TRAJ_GOAL_HEADER, vf.traj_goal_rows(summ["goals"]))],
                           "md"),
          "## Scenarios", ""]
    L.append(vf.render_blocks([("table", vf.TRAJ_HEADER, vf.traj_rows(
        {**summ["scenarios"], "all": summ["overall"],
         "envelope (all but overspeed)": summ["envelope"]}))], "md"))
    L += ["Definitions as in `plim verify --trajectories` (docs/tools.md).", ""]
    for s in summ["scenarios"]:
        L.append(f"- **{s}**: {tj.SCENARIO_HELP[s]}.")
    L.append("")
    if summ["wrong_readings"]:
        L += ["## Wrong readings (first 30)", ""]
        L.append(vf.render_blocks([("table", ["scenario", "seed", "column", "frame", "read, bits",
                                              "right, bits", "labels"],
                                    [[w["scenario"], w["seed"], w["column"], w["frame"],
                                      f"{w['read_bits']:.3f}",
                                      ", ".join(f"{x:.3f}" for x in w["acceptable_bits"])
                                      or "none", ", ".join(w["labels"]) or "-"]
                                     for w in summ["wrong_readings"]])], "md"))
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    a = parse_args(argv)
    t0 = time.perf_counter()
    out_dir = Path(a.out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        binary = vf.detect_path(a.detect)
        caps = vf.probe_detect(binary)
        results = vf.run_trajectories(tj.SCENARIOS, a.per_scenario, a.frames, a.seed, a.jobs,
                                      binary, caps, progress=sys.stderr.isatty())
    except (PlimError, OSError) as e:
        print(f"bench_tracking: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bench_tracking: interrupted", file=sys.stderr)
        return 130
    figs = vf.summarize_trajectories(results, tj.SCENARIOS, caps)
    figs["goals"] = figs["goals"] + cost_goals(out_dir, binary)
    wrongs = []
    for r in results:
        for name in vf.COLUMNS:
            c = r[name]
            if c is None:
                continue
            for i, w in enumerate(c["wrong"]):
                if w and len(wrongs) < 30:
                    t = r["truth"][i]
                    wrongs.append({"scenario": r["scenario"], "seed": r["seed"], "column": name,
                                   "frame": i, "read_bits": c["bits"][i],
                                   "acceptable_bits": t["acceptable_bits"],
                                   "labels": [k for k, v in t["labels"].items() if v]})
    summ = {
        "command": "python3 tools/bench_tracking.py " + " ".join(
            shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:])),
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "git": vf.git_state(),
        "host": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "detector": caps,
        "seed": a.seed, "per_scenario": a.per_scenario, "frames": a.frames, "jobs": a.jobs,
        "trajectories": len(results),
        "frames_total": sum(r["frames"] for r in results),
        "wall_s": time.perf_counter() - t0,
        "wrong_bits": tj.WRONG_BITS,
        "goals_target": vf.TRAJ_GOALS,
        **figs,
        "wrong_readings": wrongs,
        "per_trajectory": [{"scenario": r["scenario"], "seed": r["seed"],
                            "describe": r["describe"],
                            **{f"{c}_valid": (None if r[c] is None else sum(r[c]["valid"]))
                               for c in vf.COLUMNS},
                            **{f"{c}_wrong": (None if r[c] is None else sum(r[c]["wrong"]))
                               for c in vf.COLUMNS}} for r in results],
    }
    text = md(summ)
    with open(out_dir / "tracking.json", "w") as f:
        json.dump(summ, f, indent=1, default=float)
        f.write("\n")
    (out_dir / "tracking.md").write_text(text)
    sys.stdout.write(text)
    failed = [g for g in summ["goals"] if not g["ok"]]
    for g in failed:
        print(f"bench_tracking: goal failed: {g['goal']} on {g['scope']}"
              + (f" ({g['note']})" if g["value"] is None else f" (measured {g['value']})"))
    print(f"bench_tracking: {out_dir / 'tracking.md'}, {out_dir / 'tracking.json'} "
          f"({summ['wall_s']:.1f} s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
