#!/usr/bin/env python3
"""The numpy reference (host/plim/reference.py) against an earlier version of
itself: same readings, and microseconds per profile (development aid).

    .venv/bin/python tools/dev/bench_reference.py [--against REV] [--cases 500]
                                                  [--rounds 4]

The accuracy cases of tools/bench_detector.py (seed 1, the first CASES, as
--quick takes them) through reference.detect() of the working tree and of
the file at git revision REV (default HEAD), alternately, ROUNDS times; the
best mean per profile of each (time.perf_counter and time.process_time, the
second less moved by other load on the machine). Exit status 1 when a
reading differs.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "host"))
sys.path.insert(0, str(REPO / "tools"))

import bench_detector as bd  # noqa: E402
from plim import reference as new  # noqa: E402


def load_rev(rev: str):
    text = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:host/plim/reference.py"],
                          capture_output=True, text=True, check=True).stdout
    tmp = Path(tempfile.mkdtemp(prefix="ref.")) / "reference_rev.py"
    tmp.write_text(text)
    spec = importlib.util.spec_from_file_location("plim.reference_rev", tmp)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", default="HEAD")
    ap.add_argument("--cases", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=4)
    args = ap.parse_args(argv)
    old = load_rev(args.against)
    cases = [bd.make_case(1, i)[1] for i in range(args.cases)]
    args_ = (bd.DEGREE, bd.POLY, 1.0, bd.REF_LEN_CHECK)
    same = sum(old.detect(p, *args_) == new.detect(p, *args_) for p in cases)
    best = {}
    for _ in range(args.rounds):
        for name, mod in ((args.against, old), ("working tree", new)):
            w0, c0 = time.perf_counter(), time.process_time()
            for p in cases:
                mod.detect(p, *args_)
            w, c = time.perf_counter() - w0, time.process_time() - c0
            bw, bc = best.get(name, (float("inf"), float("inf")))
            best[name] = (min(bw, w / len(cases)), min(bc, c / len(cases)))
    for name, (w, c) in best.items():
        print(f"{name:>14}: {w * 1e6:7.0f} us per profile (wall), {c * 1e6:7.0f} us (CPU), "
              f"best of {args.rounds}, {len(cases)} cases")
    ratio = best[args.against][1] / best["working tree"][1]
    print(f"same readings: {same} of {len(cases)}; {args.against} / working tree (CPU): {ratio:.2f}")
    return 0 if same == len(cases) else 1


if __name__ == "__main__":
    sys.exit(main())
