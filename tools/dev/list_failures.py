#!/usr/bin/env python3
"""List the benchmark's invalid views, one line each (development aid).

Runs the C detector (build/lib/libplim.so) on the accuracy cases of
tools/bench_detector.py (same seed, same scenes) and prints every view that
is not valid: status, false_log2, bits, errors, erased, case number and the
scene. Then two counts behind docs/detector.md:
  - not_found with false_log2 < 0: how many are views under 64 bits, how
    many have dirt, how many have at most two errors;
  - not_found with false_log2 = 0: how many read over 1.25 times as many
    cells as the view has bits (a grid at a fraction of the pitch).

Usage (after make): .venv/bin/python tools/dev/list_failures.py [--seed S] [--cases N]
"""

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
sys.path.insert(0, str(REPO / "host"))

import bench_detector as B  # noqa: E402
from plim import native  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cases", type=int, default=2000)
    a = ap.parse_args(argv)
    if a.cases < 1 or a.seed < 0:
        ap.error("--cases must be >= 1 and --seed >= 0")
    det = native.Detector(native.Library(), degree=B.DEGREE, poly=B.POLY)
    rows = []
    for i in range(a.cases):
        scene, prof = B.make_case(a.seed, i)
        r = det.run(prof)
        if not r["valid"]:
            rows.append((r["status"], r["false_log2"], r["bits"], r["errors"], r["erased"], i,
                         scene))
    rows.sort(key=lambda x: (x[0], x[1]))
    for st, fl, bits, errors, erased, i, scene in rows:
        print(f"{st} {fl:.1f} bits={bits} errors={errors} erased={erased} case={i} "
              f"{B.scene_brief(scene)}")
    weak = [x for x in rows if x[0] == "not_found" and x[1] < 0]
    none = [x for x in rows if x[0] == "not_found" and x[1] == 0]
    view = lambda s: s.n / s.ppb  # noqa: E731
    print(f"invalid {len(rows)} of {a.cases}")
    print(f"not_found with false_log2 < 0: {len(weak)}; under 64 bits in view "
          f"{sum(view(x[6]) < 64 for x in weak)}, with dirt {sum(len(x[6].dirt) > 0 for x in weak)}, "
          f"at most two errors {sum(x[3] <= 2 for x in weak)}")
    print(f"not_found with false_log2 = 0: {len(none)}; over 1.25 cells per bit in view "
          f"{sum(x[2] > 1.25 * view(x[6]) for x in none)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
