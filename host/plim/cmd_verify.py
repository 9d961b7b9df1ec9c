"""``plim verify``: the C detector over sweeps of the docs/conventions.md section 4 envelope.

    plim verify [--out DIR] [--quick] [--seed S] [--jobs J] [--format md|html]
    plim verify --images DIR [--out OUT]
    plim verify --trajectories [--count K] [--frames N] [--seed S] [--out OUT]

Renders profiles with exact ground truth (plim.render), reads them with the
firmware's detector (build/lib/libplim.so), and writes OUT/report.md (or
report.html) with PNG plots (error against position and against every
condition, availability against every condition, an availability map over
pixels per bit and contrast-to-noise), OUT/summary.json (the figures) and
OUT/cases.json (every case: its key and its reading). See plim.verify
for the sets of cases.

--images DIR verifies frames (PGM/PNG) that each come with a JSON sidecar of
the same name holding at least position_mm (optionally pitch_mm or pitch_um,
degree, id or poly, direction, band_rows [lo, hi]), e.g. the frames of
`plim render --frames`. Each frame is read as plim-detect --frame reads it:
the firmware's frame stage (through libplim.so) finds the band and its angle
and sums it into a profile for the detector. A sidecar with band_rows names
the rows instead: the frame is then reduced to a profile by a plain sum of
those rows on the host.

--trajectories runs every trajectory scenario of plim.trajectory (smooth,
fast, slow_rate, fast_rate, dirty, gap, kidnap, foreign, drops, overspeed;
--scenario picks some), K seeded trajectories of N frames each (trajectory k
is `plim render --trajectory SCENARIO --seed S+k --count N`), through the
firmware's own program: `plim-detect --track` (tracked, docs/conventions.md
section 8.4) and plain `plim-detect` (cold), side by side. It reports per
scenario: frames, valid readings after the first valid one, wrong readings,
re-acquisition after a kidnap, sigma calibration and jumps, with a plot of
error and validity against time per scenario (OUT/report.md, summary.json,
trajectories.jsonl: every frame's truth and readings). Its goals: no wrong
reading in either column in any scenario; re-acquisition within 2 frames of
the first right cold reading after a kidnap; 93..97 % of the tracked
readings within 2 sigma and >= 99.5 % within 3 sigma. When plim-detect has
no --track, the report says so, the tracked goals are not measured, and the
exit status is 1.

Exit status 0 when the detector's goals hold (no wrong reading, valid >= 99 %,
RMS <= 0.01 bit, p99 <= 0.04 bit), 1 when one does not (each failed goal is
printed) or on a failure while working (a file that cannot be written, a
missing library), 2 for bad options, 130 after Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path
from typing import TextIO

from . import verify as vf
from .verify import VerifyError
from .argtypes import float_arg as _num, int_arg as _int
from .errors import PlimError

__all__ = ["VerifyError", "register", "cmd_verify"]


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "verify", help="verify the C detector over the envelope (report, plots, JSON)",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", "-o", default="build/verify",
                   help="output directory (default build/verify)")
    p.add_argument("--quick", action="store_true",
                   help="fewer cases (about 10 s) instead of the full sweep (about a minute)")
    p.add_argument("--seed", type=_int, default=1, help="random seed (default 1)")
    p.add_argument("--scale", type=_num, default=1.0,
                   help="multiply the number of cases per point/set by this (default 1)")
    p.add_argument("--jobs", "-j", type=_int, default=None,
                   help="worker processes (default: min(2, CPUs))")
    p.add_argument("--format", choices=("md", "html"), default="md",
                   help="report format (default md)")
    p.add_argument("--images", default=None, metavar="DIR",
                   help="verify the frames in DIR (each with a JSON sidecar of known "
                        "position), read by the firmware's frame stage and detector "
                        "(a plain band sum when the sidecar gives band_rows), instead of "
                        "the synthetic sweeps")
    g = p.add_argument_group("trajectories")
    g.add_argument("--trajectories", action="store_true",
                   help="the trajectory scenarios through plim-detect --track and plain "
                        "plim-detect, instead of the sweeps")
    g.add_argument("--count", type=_int, default=None,
                   help="trajectories per scenario (default 3)")
    g.add_argument("--frames", type=_int, default=None,
                   help="frames per trajectory (default 500)")
    g.add_argument("--scenario", action="append", default=None, metavar="NAME",
                   help="run this scenario only (repeat for more; default all)")
    g.add_argument("--detect", default=None, metavar="BIN",
                   help="the detector program (default build/bin/plim-detect)")
    p.add_argument("--lib", default=None,
                   help="detector library (default $PLIM_LIB or build/lib/libplim.so)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_verify)
    return p


def cmd_verify(args, out: TextIO) -> int:
    a = args
    if a.seed < 0:
        raise VerifyError(f"--seed must be 0 or more (got {a.seed})")
    if not (a.scale > 0 and a.scale <= 100):
        raise VerifyError(f"--scale must be in (0, 100] (got {a.scale:g})")
    jobs = a.jobs if a.jobs is not None else max(1, min(2, os.cpu_count() or 1))
    if jobs < 1 or jobs > 256:
        raise VerifyError(f"--jobs must be in 1..256 (got {jobs})")
    if a.lib is not None and not Path(a.lib).is_file():
        raise VerifyError(f"--lib {a.lib}: no such file")
    out_dir = Path(a.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise VerifyError(f"--out {out_dir}: not a directory")
    traj_only = [("--count", a.count), ("--frames", a.frames), ("--scenario", a.scenario),
                 ("--detect", a.detect)]
    if not a.trajectories:
        for flag, v in traj_only:
            if v is not None:
                raise VerifyError(f"{flag} is for --trajectories")
    else:
        from . import trajectory as tj
        if a.images is not None:
            raise VerifyError("give --trajectories or --images, not both")
        if a.quick or a.scale != 1.0:
            raise VerifyError("--quick and --scale are for the sweeps, not --trajectories")
        if a.count is not None and not 1 <= a.count <= 1000:
            raise VerifyError(f"--count must be in 1..1000 (got {a.count})")
        if a.frames is not None and not tj.MIN_FRAMES <= a.frames <= 100000:
            raise VerifyError(f"--frames must be in {tj.MIN_FRAMES}..100000 (got {a.frames})")
        for name in a.scenario or ():
            if name not in tj.SCENARIOS:
                raise VerifyError(f"--scenario {name}: no such scenario (scenarios: "
                                  f"{', '.join(tj.SCENARIOS)})")
        if a.detect is not None and not Path(a.detect).is_file():
            raise VerifyError(f"--detect {a.detect}: no such file")
    if a.images is not None:
        if a.quick or a.scale != 1.0:
            raise VerifyError("--quick and --scale are for the sweeps, not --images")
        if not Path(a.images).is_dir():
            raise VerifyError(f"--images {a.images}: not a directory")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PlimError(f"--out {out_dir}: cannot create the directory: "
                        f"{e.strerror or e}") from None
    argv = [x for x in sys.argv[1:]] if sys.argv and sys.argv[0].endswith("plim") else None
    command = "plim " + " ".join(shlex.quote(x) for x in argv) if argv else "plim verify"
    if a.trajectories:
        return _trajectories(a, out_dir, jobs, command, out)
    if a.images is not None:
        summ = vf.verify_images(Path(a.images), out_dir, a.format, a.lib,
                                progress=not a.no_progress, command=command)
    else:
        summ = vf.verify_sweeps(out_dir, seed=a.seed, quick=a.quick, scale=a.scale, jobs=jobs,
                                fmt_kind=a.format, lib_path=a.lib, progress=not a.no_progress,
                                command=command)
    o = summ["overall"]
    out.write(f"plim verify: {summ['cases']} cases in {summ['wall_s']:.1f} s: valid "
              f"{vf.fmt(o['valid_pct'], pct=True)}, wrong {o['wrong']}, RMS "
              f"{vf.fmt(o['rms_bits'])} bit, p99 {vf.fmt(o['p99_bits'])} bit "
              f"(all cases)\n")
    if "envelope" in summ["sets"]:
        e = summ["sets"]["envelope"]
        out.write(f"plim verify: envelope set: valid {vf.fmt(e['valid_pct'], pct=True)}, "
                  f"wrong {e['wrong']}, RMS {vf.fmt(e['rms_bits'])} bit, p99 "
                  f"{vf.fmt(e['p99_bits'])} bit\n")
    out.write(f"plim verify: report {summ['report']}, summary {out_dir / 'summary.json'}\n")
    failed = [g for g in summ["goals"] if not g["ok"]]
    for g in failed:
        out.write(f"plim verify: goal failed: {g['goal']} on {g['scope']} "
                  f"(measured {vf.fmt(g['value'], pct=g['goal'].startswith('valid'))})\n")
    if not failed:
        out.write("plim verify: all goals hold\n")
    return 1 if failed else 0



def _trajectories(a, out_dir: Path, jobs: int, command: str, out: TextIO) -> int:
    summ = vf.verify_trajectories(out_dir, count=a.count or 3, frames=a.frames or 500,
                                  seed=a.seed, jobs=jobs, scenarios=a.scenario,
                                  binary=a.detect, fmt_kind=a.format,
                                  progress=not a.no_progress, command=command)
    caps = summ["detector"]
    out.write(f"plim verify: {summ['trajectories']} trajectories, {summ['frames_total']} "
              f"frames in {summ['wall_s']:.1f} s; tracked: "
              + ("plim-detect --track" if caps["track"] else
                 f"not available ({caps['track_note']})") + "\n")
    for name, f in list(summ["scenarios"].items()) + [("all", summ["overall"])]:
        t, c = f["tracked"], f["cold"]
        s = f["sigma"]
        out.write(f"plim verify: {name}: {f['frames']} frames; valid tracked "
                  f"{vf._pct(t['valid_after_first_pct'])}, cold "
                  f"{vf._pct(c['valid_after_first_pct'])}; wrong tracked "
                  f"{'-' if t['wrong'] is None else t['wrong']}, cold {c['wrong']}"
                  + (f"; kidnaps {f['kidnaps']}, re-acquired after "
                     + (", ".join("never" if x is None else str(x)
                                  for x in f["reacquire_frames"]) or "-") + " frames"
                     if f["kidnaps"] else "")
                  + ("" if f["tracking_pct"] is None else
                     f"; tracking used {vf._pct(f['tracking_pct'])}")
                  + ("" if s is None else "; within 1/2/3 sigma " + " / ".join(
                      vf._pct(s[f"within_{k}sigma_pct"]) for k in (1, 2, 3)))
                  + "\n")
    out.write(f"plim verify: report {summ['report']}, summary {out_dir / 'summary.json'}\n")
    failed = [g for g in summ["goals"] if not g["ok"]]
    for g in failed:
        v = g["value"]
        if v is None:
            note = "not measured" if g["note"].startswith("not measured") else g["note"]
            out.write(f"plim verify: goal failed: {g['goal']} on {g['scope']} ({note})\n")
        else:
            out.write(f"plim verify: goal failed: {g['goal']} on {g['scope']} (measured "
                      + (f"{v:.2f}" if isinstance(v, float) else f"{v}") + ")\n")
    if not failed:
        out.write("plim verify: all goals hold\n")
    return 1 if failed else 0
