#!/usr/bin/env python3
"""Where the Cortex-M7 build of the detector spends its instructions, per
function (development aid).

    make size build/arm/count/libqemu_prof.so
    .venv/bin/python tools/dev/arm_profile.py [--n 1024] [--count 64] [--seed 1]
                                              [--top 25] [--function NAME]
                                              [--profile FILE]

The profiles are tools/arm_count.py's typical tape profiles of N samples
(the same rng, `[seed, 3, N, j]`), or the one profile of FILE (a line of
samples, as plim-detect reads). They run through build/arm/count/
arm-count.elf (make size) under qemu-arm with the plugin
tools/dev/qemu_prof.c, which counts every guest instruction per address;
the addresses are summed per function of the ELF's symbol table and divided
by the number of profiles. The whole run is counted: arm_count.c's reading
of its input shows as functions of its own (read_all and libc's). With
--function NAME, the function's instructions (objdump) with the times each
ran per profile.
"""

from __future__ import annotations

import argparse
import bisect
import collections
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
sys.path.insert(0, str(REPO / "host"))

import arm_count  # noqa: E402

PLUGIN = REPO / "build" / "arm" / "count" / "libqemu_prof.so"


def per_address(profiles, elf: Path, plugin: Path) -> dict[int, int]:
    """Instructions executed per guest address over all the profiles."""
    with tempfile.TemporaryDirectory(prefix="arm_profile.") as tmp:
        data, out = Path(tmp) / "profiles.bin", Path(tmp) / "pc.txt"
        arm_count.write_profiles(data, profiles)
        cmd = [arm_count.tool("qemu-arm"), "-cpu", arm_count.QEMU_CPU, "-plugin",
               f"{plugin},out={out}", str(elf), str(data)]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
        if r.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: exit {r.returncode}: {r.stderr.strip()[-400:]}")
        pcs = {}
        for line in out.read_text().splitlines():
            a, c = line.split()
            pcs[int(a, 16)] = int(c)
    return pcs


def functions(elf: Path) -> list[tuple[int, int, str]]:
    """(start, size, name) of the ELF's functions, in address order."""
    nm = shutil.which("arm-none-eabi-nm") or "arm-none-eabi-nm"
    out = subprocess.run([nm, "-S", "--defined-only", str(elf)], capture_output=True,
                         text=True, check=True).stdout
    syms = []
    for line in out.splitlines():
        f = line.split()
        if len(f) == 4 and f[2] in "tTwW":
            syms.append((int(f[0], 16) & ~1, int(f[1], 16), f[3]))
    return sorted(syms)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1024, help="samples per profile (default 1024)")
    ap.add_argument("--count", type=int, default=64, help="profiles (default 64)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--top", type=int, default=25, help="functions listed (default 25)")
    ap.add_argument("--function", help="list this function's instructions with their counts")
    ap.add_argument("--profile", type=Path, help="one profile from this file instead")
    ap.add_argument("--elf", type=Path, default=arm_count.ELF)
    ap.add_argument("--plugin", type=Path, default=PLUGIN)
    args = ap.parse_args(argv)
    for path, how in ((args.elf, "make size"), (args.plugin, f"make {PLUGIN.relative_to(REPO)}")):
        if not path.exists():
            print(f"arm_profile: {path} is missing: {how}", file=sys.stderr)
            return 2
    if args.profile:
        profiles = [np.array(args.profile.read_text().split(), dtype=np.int64)]
    else:
        profiles = [arm_count.typical_profile(args.seed, args.n, j) for j in range(args.count)]
    pcs = per_address(profiles, args.elf, args.plugin)
    k = len(profiles)
    if args.function:
        objdump = shutil.which("arm-none-eabi-objdump") or "arm-none-eabi-objdump"
        dis = subprocess.run([objdump, "-d", "--no-show-raw-insn", str(args.elf)],
                             capture_output=True, text=True, check=True).stdout
        on = False
        for line in dis.splitlines():
            if line.endswith(f"<{args.function}>:"):
                on = True
                continue
            if on and not line.strip():
                break
            if on and ":" in line:
                try:
                    a = int(line.split(":")[0], 16)
                except ValueError:
                    continue
                print(f"{pcs.get(a, 0) / k:10.1f} {line}")
        if not on:
            print(f"arm_profile: no function {args.function} in {args.elf}", file=sys.stderr)
            return 2
        return 0
    syms = functions(args.elf)
    starts = [s[0] for s in syms]
    per = collections.Counter()
    for a, c in pcs.items():
        i = bisect.bisect_right(starts, a) - 1
        per[syms[i][2] if i >= 0 and a < syms[i][0] + syms[i][1] else "?"] += c
    total = sum(per.values())
    print(f"{k} profile(s), {total / k:,.0f} instructions per profile in all "
          f"(input reading included):")
    for name, c in per.most_common(args.top):
        print(f"  {c / k:12,.0f} {100 * c / total:6.2f} %  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
