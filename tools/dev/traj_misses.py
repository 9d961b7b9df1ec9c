#!/usr/bin/env python3
"""Where the trajectory benchmark's missing frames are (development aid).

    .venv/bin/python tools/dev/traj_misses.py [--detect BIN] [--seed 1] [--count 20]
                                              [--frames 500] [SCENARIO ...]

Reads each trajectory (scenario, seeds seed..seed+count-1) with
plim-detect, cold and --track, as tools/bench_tracking.py does, and counts
the frames its "valid after the first valid reading" rows count (with tape
in view, from the first valid reading of either column on; every frame
when there is none) and those of them the tracked column leaves invalid,
all and with 32 bits or more of code in view. Prints one line per
trajectory with a missing frame, then the totals per scenario (how many
in trajectories that never read valid). Default: the envelope's scenarios.
"""

from __future__ import annotations

import argparse
import collections
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "host"))

from plim import trajectory as tj  # noqa: E402
from plim import verify as vf  # noqa: E402


def one(job):
    """One trajectory's counts, by the benchmark's own definitions
    (verify.trajectory_figures() of that trajectory alone)."""
    r = vf.score_trajectory(vf.run_trajectory(job))
    fig = vf.trajectory_figures([r])
    t = fig["tracked"]
    ever = any(r[c]["valid"][i] for c in ("tracked", "cold") for i in range(len(r["truth"])))
    return (job[0], job[1], fig["counted"], fig["counted"] - t["valid_after_first"],
            fig["counted_full"], fig["counted_full"] - t["valid_after_first_full"], ever,
            r["describe"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=None)
    ap.add_argument("--detect", default=str(REPO / "build" / "bin" / "plim-detect"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args(argv)
    scenarios = a.scenarios or [s for s in tj.SCENARIOS if s != "overspeed"]
    bad = [s for s in scenarios if s not in tj.SCENARIOS]
    if bad:
        ap.error(f"unknown scenario {bad[0]!r} (one of {', '.join(tj.SCENARIOS)})")
    if not Path(a.detect).is_file():
        ap.error(f"--detect {a.detect}: no such file")
    caps = vf.probe_detect(a.detect)
    if not caps["track"]:
        ap.error(f"--detect {a.detect}: no --track ({caps['track_note']})")
    jobs = [(s, seed, a.frames, a.detect, caps) for s in scenarios
            for seed in range(a.seed, a.seed + a.count)]
    with ProcessPoolExecutor(max(1, a.jobs)) as ex:
        res = list(ex.map(one, jobs))
    per = collections.defaultdict(lambda: [0, 0, 0, 0, 0, 0, 0])
    for s, seed, c, m, cf, mf, ever, d in res:
        per[s] = [x + y for x, y in zip(per[s], (c, m, cf, mf) + ((1, m, mf) if not ever
                                                                    else (0, 0, 0)))]
        if m or mf:
            print(f"{s:9s} seed {seed:3d}: missing {m:4d} of {c:4d}, with >= 32 bits {mf:4d} "
                  f"of {cf:4d}{'' if ever else ', never valid'}; {d[:110]}")
    print()
    tot = [0, 0, 0, 0]
    for s in scenarios:
        t = per[s]
        tot = [x + y for x, y in zip(tot, t[:4])]
        print(f"{s:9s} missing {t[1]:5d} of {t[0]:6d}, with >= 32 bits {t[3]:5d} of {t[2]:6d}; "
              f"{t[4]} never valid ({t[5]} and {t[6]} of those)")
    print(f"{'all':9s} missing {tot[1]:5d} of {tot[0]:6d}, with >= 32 bits {tot[3]:5d} of {tot[2]:6d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
