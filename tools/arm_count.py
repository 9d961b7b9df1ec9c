#!/usr/bin/env python3
"""Instructions the Cortex-M7 build of plim_det_run() executes per profile.

    .venv/bin/python tools/arm_count.py [--elf build/arm/count/arm-count.elf]
        [--plugin build/arm/count/libqemu_count.so] [--seed 1] [--json FILE]
        [--check]

tools/arm_count.c (linked with the core's objects as `make size` compiles
them: arm-none-eabi-gcc -mcpu=cortex-m7 -mthumb -Os) runs under qemu-arm
(linux-user, Debian's qemu-user) with the counting plugin tools/qemu_count.c,
which counts every guest instruction executed between the program's two
markers around each plim_det_run() call; the markers' own cost (an empty
bracket, measured in the same run) is subtracted, so a figure is the call
with its argument setup. Counts are exact and deterministic: the same
profiles give the same figures on any machine with this toolchain.

Profiles (the kinds of tools/bench_detector.py, default tape and
configuration):
  typical   tape profiles over the envelope at fixed N, the speed profiles
            of the benchmark: rng [seed, 3, N, j], render.sample_scene(rng,
            n=N), render_profile; TYPICAL_PER_N at each N of TYPICAL_N and
            at the N of each fuzz input below
  non-tape  each kind of render.DISTRACTOR_KINDS and "other_id" (a family 16
            tape of another ID), KIND_PER_N at each N of KIND_N:
            rng [seed, 5, N, kind index, j]
  fuzz      the libFuzzer inputs of fuzz_det (tests/fuzz/corpus/fuzz_det,
            tests/fuzz/regressions/fuzz_det): the profile is the input from
            byte 36 on, uint16 little-endian (tests/fuzz/fuzz_det.c)

Reported: per N the median and largest count of the typical profiles; per
non-tape kind and N, and per fuzz input, the largest count and its multiple
of the typical median at the same N. The worst-case bound: no profile costs
more than BOUND times the typical median of its N; --check exits 1 when one
does.

Python use (tests/host/test_arm_count.py): count(profiles) -> one dict per
profile (n, ret, status, valid, position_q16, bits, insns).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

from plim import render  # noqa: E402
from plim.sequence import primitive_polys, reciprocal  # noqa: E402

ELF = REPO / "build" / "arm" / "count" / "arm-count.elf"
PLUGIN = REPO / "build" / "arm" / "count" / "libqemu_count.so"
QEMU_CPU = "cortex-a15"   # linux-user does not start M-profile images; Thumb-2 runs alike
POLY = 0x1002D
TYPICAL_N = (128, 256, 512, 1024, 4096)
TYPICAL_PER_N = 64
KIND_N = (256, 1024, 4096)
KIND_PER_N = 16
NON_TAPE_KINDS = tuple(render.DISTRACTOR_KINDS) + ("other_id",)
FUZZ_DIRS = ("tests/fuzz/corpus/fuzz_det", "tests/fuzz/regressions/fuzz_det")
FUZZ_HEADER = 36
BOUND = 20.0  # docs/detector.md, "Instructions on the Cortex-M7 build"
GOAL_TYPICAL_1024 = 150000  # the lean cold path's goals, reported, not checked
GOAL_TAPE_SPREAD = 3.0
MAX_N = 4096


def tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise RuntimeError(f"{name} not found (make size installs qemu-user and "
                           "gcc-arm-none-eabi)")
    return path


def markers(elf: Path) -> tuple[int, int]:
    out = subprocess.run([tool("arm-none-eabi-nm"), str(elf)], capture_output=True,
                         text=True, check=True).stdout
    addr = {}
    for line in out.splitlines():
        f = line.split()
        if len(f) == 3 and f[2] in ("arm_count_begin", "arm_count_end"):
            addr[f[2]] = int(f[0], 16) & ~1   # a Thumb symbol's bit 0 is the state
    if len(addr) != 2:
        raise RuntimeError(f"{elf}: no arm_count_begin/arm_count_end")
    return addr["arm_count_begin"], addr["arm_count_end"]


def write_profiles(path: Path, profiles) -> None:
    """The profiles (uint16 arrays, N <= 4096) as tools/arm_count.c reads
    them: per profile its length (uint32, little-endian), then its samples."""
    profiles = [np.asarray(p, dtype="<u2") for p in profiles]
    for p in profiles:
        if len(p) > MAX_N:
            raise ValueError(f"a profile of {len(p)} samples (at most {MAX_N})")
    with open(path, "wb") as f:
        for p in profiles:
            f.write(struct.pack("<I", len(p)) + p.tobytes())


def count(profiles, elf: Path = ELF, plugin: Path = PLUGIN) -> list[dict]:
    """Run every profile (uint16 arrays, N <= 4096) through the ARM build;
    one dict per profile, in order."""
    profiles = list(profiles)
    begin, end = markers(elf)
    with tempfile.TemporaryDirectory(prefix="arm_count.") as tmp:
        data, counts = Path(tmp) / "profiles.bin", Path(tmp) / "counts.txt"
        write_profiles(data, profiles)
        cmd = [tool("qemu-arm"), "-cpu", QEMU_CPU, "-plugin",
               f"{plugin},begin={begin:#x},end={end:#x},out={counts}", str(elf), str(data)]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr.strip()[-400:]}")
        lines = [list(map(int, s.split())) for s in p.stdout.splitlines()]
        insns = [int(s) for s in counts.read_text().split()]
    if len(lines) != len(profiles) + 1 or len(insns) != len(lines):
        raise RuntimeError(f"{len(profiles)} profiles, {len(lines)} result lines, "
                           f"{len(insns)} counts")
    if lines[0][0] != -1:
        raise RuntimeError("the first bracket is not the empty one")
    empty = insns[0]
    out = []
    for (index, n, ret, status, valid, pos, bits), c in zip(lines[1:], insns[1:]):
        out.append({"n": n, "ret": ret, "status": status, "valid": valid,
                    "position_q16": pos, "bits": bits, "insns": c - empty})
    return out


def typical_profile(seed: int, n: int, j: int) -> np.ndarray:
    rng = np.random.default_rng([seed, 3, n, j])
    scene = render.sample_scene(rng, n=n)
    return render.render_profile(scene, rng)


def other_id_polys():
    recip = reciprocal(POLY, 16)
    return [int(p) for p in primitive_polys(16) if int(p) not in (POLY, recip)]


def non_tape_profile(seed: int, kind_index: int, kind: str, n: int, j: int, polys16) -> np.ndarray:
    rng = np.random.default_rng([seed, 5, n, kind_index, j])
    if kind == "other_id":
        poly = polys16[int(rng.integers(0, len(polys16)))]
        return render.render_profile(render.sample_scene(rng, poly=poly, n=n), rng)
    return render.render_distractor(kind, rng, n)


def fuzz_profiles():
    """(name, profile) of each fuzz_det input."""
    out = []
    for d in FUZZ_DIRS:
        for path in sorted((REPO / d).glob("*")):
            if path.is_file() and path.name != "README.md":
                raw = path.read_bytes()[FUZZ_HEADER:]
                raw = raw[:len(raw) // 2 * 2]
                out.append((f"{d}/{path.name}", np.frombuffer(raw, dtype="<u2")[:MAX_N]))
    return out


def measure(seed: int = 1, elf: Path = ELF, plugin: Path = PLUGIN) -> dict:
    polys16 = other_id_polys()
    fuzz = fuzz_profiles()
    sizes = sorted(set(TYPICAL_N) | {len(p) for _, p in fuzz if 128 <= len(p) <= MAX_N})
    jobs = []   # (group, key, profile)
    for n in sizes:
        for j in range(TYPICAL_PER_N):
            jobs.append(("typical", (n, j), typical_profile(seed, n, j)))
    for ki, kind in enumerate(NON_TAPE_KINDS):
        for n in KIND_N:
            for j in range(KIND_PER_N):
                jobs.append(("non_tape", (kind, n, j),
                             non_tape_profile(seed, ki, kind, n, j, polys16)))
    for name, prof in fuzz:
        jobs.append(("fuzz", name, prof))
    res = count([p for _, _, p in jobs], elf, plugin)

    typical = {}
    for (g, key, _), r in zip(jobs, res):
        if g == "typical":
            typical.setdefault(key[0], []).append(r)
    rep = {"seed": seed, "bound": BOUND, "typical": [], "non_tape": [], "fuzz": []}
    median = {}
    for n, rs in sorted(typical.items()):
        c = [r["insns"] for r in rs]
        median[n] = statistics.median(c)
        rep["typical"].append({"n": n, "profiles": len(c), "median": median[n], "max": max(c),
                               "valid": sum(r["valid"] for r in rs)})
    groups = {}
    for (g, key, _), r in zip(jobs, res):
        if g == "non_tape":
            groups.setdefault((key[0], key[1]), []).append((key[2], r))
    for (kind, n), rs in groups.items():
        j, worst = max(rs, key=lambda t: t[1]["insns"])
        rep["non_tape"].append({"kind": kind, "n": n, "profiles": len(rs),
                                "median": statistics.median(r["insns"] for _, r in rs),
                                "max": worst["insns"], "max_j": j,
                                "ratio": worst["insns"] / median[n],
                                "valid": sum(r["valid"] for _, r in rs)})
    for (g, key, _), r in zip(jobs, res):
        if g == "fuzz":
            rep["fuzz"].append({"input": key, "n": r["n"], "ret": r["ret"], "status": r["status"],
                                "insns": r["insns"],
                                "ratio": r["insns"] / median[r["n"]] if r["n"] in median else None})
    ratios = [(e["ratio"], f"{e['kind']} N={e['n']} j={e['max_j']}") for e in rep["non_tape"]]
    ratios += [(e["ratio"], e["input"]) for e in rep["fuzz"] if e["ratio"] is not None]
    # the typical profiles against their own median
    ratios += [(e["max"] / e["median"], f"typical N={e['n']}") for e in rep["typical"]]
    worst = max(ratios)
    rep["worst"] = {"ratio": worst[0], "what": worst[1]}
    return rep


def print_report(rep: dict) -> None:
    print("instructions per plim_det_run() call, Cortex-M7 build (-mcpu=cortex-m7 -mthumb -Os),")
    print(f"counted under qemu-arm -cpu {QEMU_CPU} with tools/qemu_count.c (exact, deterministic):")
    print(f"  typical tape profiles (rng [{rep['seed']}, 3, N, j]): N, profiles, median, max, valid")
    for e in rep["typical"]:
        print(f"    N = {e['n']:4d}  {e['profiles']:3d}  {e['median']:10.0f}  {e['max']:10d}"
              f"  {e['valid']}/{e['profiles']}")
    print(f"  non-tape profiles (rng [{rep['seed']}, 5, N, kind, j]): kind, N, median, max,"
          " max / typical median of N")
    for e in rep["non_tape"]:
        print(f"    {e['kind']:9s} N = {e['n']:4d}  {e['median']:10.0f}  {e['max']:10d}"
              f"  {e['ratio']:5.2f}")
    print("  fuzz_det inputs: N, return, status, instructions, / typical median of N")
    for e in rep["fuzz"]:
        ratio = f"{e['ratio']:5.2f}" if e["ratio"] is not None else "    -"
        print(f"    {e['input']:58s} N = {e['n']:4d}  {e['ret']:3d} {e['status']}"
              f"  {e['insns']:10d}  {ratio}")
    w = rep["worst"]
    verdict = "within" if w["ratio"] <= rep["bound"] else "OVER"
    print(f"  worst case: {w['ratio']:.2f} x the typical median of its N ({w['what']});"
          f" bound {rep['bound']:.1f} x: {verdict}")
    # the lean cold path's goals (docs/detector.md, "The cold path in fewer instructions")
    t = {e["n"]: e for e in rep["typical"]}
    if 1024 in t:
        m = t[1024]["median"]
        print(f"  goal: typical median at N = 1024 <= {GOAL_TYPICAL_1024:,}: {m:,.0f}"
              f" ({'met' if m <= GOAL_TYPICAL_1024 else 'not met'})")
    tape = ", ".join(f"N = {e['n']} {e['max'] / e['median']:.2f}" for e in rep["typical"])
    print(f"  goal: largest typical tape view <= {GOAL_TAPE_SPREAD:g} x the median of its N: {tape}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--elf", type=Path, default=ELF)
    ap.add_argument("--plugin", type=Path, default=PLUGIN)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--check", action="store_true",
                    help="exit 1 when a profile exceeds the worst-case bound")
    args = ap.parse_args(argv)
    try:
        rep = measure(args.seed, args.elf, args.plugin)
    except (RuntimeError, OSError, subprocess.SubprocessError) as e:
        print(f"arm_count: {e}", file=sys.stderr)
        return 1
    print_report(rep)
    if args.json:
        os.makedirs(args.json.parent, exist_ok=True)
        args.json.write_text(json.dumps(rep, indent=1) + "\n")
    if args.check and rep["worst"]["ratio"] > rep["bound"]:
        print("arm_count: a profile exceeds the worst-case bound", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
