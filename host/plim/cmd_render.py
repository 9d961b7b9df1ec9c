"""``plim render``: synthetic line profiles and camera frames with ground truth.

    plim render [-o FILE.txt|-] [--truth FILE.jsonl] [--count N] [--seed S] ...
    plim render --frames -o DIR [--format pgm|png] [--count N] ...
    plim render [--frames -o DIR] --trajectory trapezoid --length-mm 200 ...
    plim render --trajectory SCENARIO [--seed S] [--count N] -o FILE.txt

Profiles (plim.render): docs/conventions.md section 3 text, one profile per line, with a
ground-truth JSON lines file beside it (one object per profile, in order:
Scene.truth() plus the whole scene). Frames (plim.frames): one PGM/PNG per
frame with a JSON sidecar of the same name (position_mm under the frame
centre by the perpendicular-foot rule of docs/conventions.md section 3, lateral_px,
angle_deg, ppb, direction, the scene), and DIR/truth.jsonl listing all.

Every envelope parameter not given is drawn (seeded) over docs/conventions.md section 4 by
plim.render.sample_scene (frames: plim.frames.sample_frame), item i from
numpy.random.default_rng([seed, i]); --nominal starts from the plain
defaults of plim.render.Scene instead. A demo trajectory (trapezoid, constant, sine) draws the scene once and
moves the position along the speed profile, the motion blur following the
speed (speed x exposure).

A trajectory scenario (smooth, fast, slow_rate, fast_rate, dirty, gap,
kidnap, foreign, drops, overspeed: plim.trajectory) is a sequence of N
frames (--count, default 500) of one sensor on a moving axis over the motion
envelope of docs/conventions.md section 8, with dirt fixed on the tape,
joints, lifts, kidnaps, stretches printed for another position, dropped
frames and stalls as the scenario has them. It is written in the trajectory
text form of docs/conventions.md section 8.1 (each line t=MICROSECONDS, the
end of the frame's exposure, then the samples), its truth beside it as JSON
lines (one object per frame: the line, the time, the acceptable readings,
the labels, the scene; docs/tools.md). The same scenario, seed and count
give the same files.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import TextIO

import numpy as np

from . import frames as fr
from . import render
from . import sequence as sq
from . import trajectory as tj
from .argtypes import add_pitch_options, float_arg as _num, int_arg as _int
from .errors import PlimError, UsageError, write_error


class RenderError(UsageError):
    """A bad option value of ``plim render``: one line, exit status 2."""


# envelope options: (flag, Scene field, type, help)
SCENE_OPTIONS = [
    ("--ppb", "ppb", _num, "pixels per bit at the reference point (2.5..12)"),
    ("--blur-px", "blur_px", _num, "optical blur, Gaussian sigma in pixels (up to 1.5)"),
    ("--motion-bits", "motion_bits", _num, "motion blur, box length in bits (up to 0.5)"),
    ("--cnr", "cnr", _num, "contrast-to-noise, white-black over noise sigma (>= 10; inf: "
                           "no noise); per row for profiles, per pixel for frames"),
    ("--tilt", "tilt", _num, "scale change from tilt at the right end (+-0.02)"),
    ("--distortion", "distortion", _num, "radial lens distortion at the ends (+-0.02)"),
    ("--level", "level", _num, "illumination level, fraction of full scale (0.1..0.9)"),
    ("--gradient", "gradient", _num, "illumination gradient over the view (+-0.25)"),
    ("--vignetting", "vignetting", _num, "vignetting at the ends (-0.15..0)"),
    ("--black", "black", _num, "black reflectance relative to white (0..0.4)"),
    ("--spread-bits", "spread_bits", _num, "ink spread on each edge, bits (+-0.15)"),
    ("--depth", "depth", _int, "sample depth, bits (8..16)"),
]


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "render", help="synthetic line profiles or camera frames with ground truth",
        description=__doc__.split("\n\n", 1)[1].split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_argument_group("output")
    g.add_argument("--frames", action="store_true",
                   help="render 2-D camera frames instead of line profiles")
    g.add_argument("-o", "--out", default=None,
                   help="profiles: text file or '-' for standard output (default '-'); "
                        "frames: output directory (required)")
    g.add_argument("--truth", default=None,
                   help="profiles: ground-truth JSON lines file (default: OUT with the "
                        "suffix .truth.jsonl; none when OUT is standard output)")
    g.add_argument("--format", choices=("pgm", "png"), default="pgm",
                   help="frames: file format (default pgm, binary)")
    g.add_argument("--prefix", default="frame_", help="frames: file name prefix (default frame_)")
    g = p.add_argument_group("what to render")
    g.add_argument("--count", type=_int, default=None,
                   help="number of profiles/frames (default 1; with a demo --trajectory: "
                        "at most this many; with a trajectory scenario: this many, "
                        f"default {tj.DEFAULT_FRAMES})")
    g.add_argument("--seed", type=_int, default=1, help="random seed (default 1)")
    g.add_argument("--position-mm", type=_num, default=None,
                   help="true position (tape coordinate under the reference point); "
                        "with --trajectory the start (default 1000)")
    g.add_argument("--nominal", action="store_true",
                   help="parameters not given take plim.render.Scene's defaults (a clean, "
                        "ideal view) instead of a random draw over the envelope")
    g = p.add_argument_group("trajectories")
    g.add_argument("--trajectory", choices=fr.TRAJECTORY_KINDS + tj.SCENARIOS, default=None,
                   metavar="KIND",
                   help="a demo move along a speed profile, one item per frame time ("
                        + ", ".join(fr.TRAJECTORY_KINDS) + "; the options below), or a "
                        "trajectory scenario with its truth (" + ", ".join(tj.SCENARIOS)
                        + "; profiles with t= tokens)")
    g.add_argument("--length-mm", type=_num, default=None,
                   help="demo: length of the move, negative backwards (default 100)")
    g.add_argument("--v-max", type=_num, default=None,
                   help="demo: speed limit, mm/s (default 50)")
    g.add_argument("--accel", type=_num, default=None,
                   help="demo: acceleration limit, mm/s^2 (default 200)")
    g.add_argument("--fps", type=_num, default=None,
                   help="demo: frames per second (default 30)")
    g.add_argument("--exposure-ms", type=_num, default=None,
                   help="demo: exposure time: motion blur = speed x exposure (default 2 ms)")
    g.add_argument("--dwell-s", type=_num, default=None,
                   help="demo: standstill before and after the move, s (default 0)")
    g = p.add_argument_group("tape")
    g.add_argument("--degree", "-M", type=_int, default=16, help="sequence family (default 16)")
    gi = g.add_mutually_exclusive_group()
    gi.add_argument("--id", type=_int, default=None, help="polynomial ID (default 0)")
    gi.add_argument("--poly", type=_int, default=None, help="polynomial word instead of an ID")
    add_pitch_options(g, 1.0)
    g = p.add_argument_group("envelope (docs/conventions.md section 4; default: a seeded random draw)")
    g.add_argument("--n", type=_int, default=None, help="profiles: samples per profile")
    g.add_argument("--rows", type=_int, default=None,
                   help="profiles: rows summed into each sample")
    for flag, _name, typ, hlp in SCENE_OPTIONS:
        g.add_argument(flag, type=typ, default=None, help=hlp)
    g.add_argument("--blur-bits", type=_num, default=None,
                   help="optical blur sigma in bits instead of --blur-px (up to 0.35)")
    g.add_argument("--dirt", type=_int, default=None,
                   help="dirt blobs across the tape (0..2 in the envelope), drawn at random")
    gd = g.add_mutually_exclusive_group()
    gd.add_argument("--reverse", dest="reverse", action="store_const", const=True, default=None,
                    help="sensor mounted reverse (tape coordinate falls with x)")
    gd.add_argument("--forward", dest="reverse", action="store_const", const=False,
                    help="sensor mounted forward")
    g.add_argument("--tilt-deg", type=_num, default=None,
                   help="perspective: camera turned by this angle about the axis across the "
                        "tape (needs --focal-px; sets the tilt scale change)")
    g.add_argument("--standoff-mm", type=_num, default=None,
                   help="perspective: distance from the tape plane (with --focal-px sets ppb)")
    g.add_argument("--focal-px", type=_num, default=None, help="perspective: focal length, pixels")
    g = p.add_argument_group("frames")
    g.add_argument("--width", type=_int, default=fr.DEFAULT_WIDTH,
                   help=f"frame width (default {fr.DEFAULT_WIDTH})")
    g.add_argument("--height", type=_int, default=fr.DEFAULT_HEIGHT,
                   help=f"frame height (default {fr.DEFAULT_HEIGHT})")
    g.add_argument("--band-px", type=_num, default=fr.DEFAULT_BAND,
                   help=f"tape band height, pixels (default {fr.DEFAULT_BAND:g})")
    g.add_argument("--lateral-px", type=_num, default=None,
                   help="signed distance of the tape centre line from the frame centre "
                        "(positive: below)")
    g.add_argument("--angle-deg", type=_num, default=None,
                   help="rotation of the tape against the rows (within +-3 in docs/conventions.md section 3)")
    g.add_argument("--spots", type=_int, default=None, help="dirt spots on the tape (count)")
    g.add_argument("--scratches", type=_int, default=None,
                   help="scratches on the window (count)")
    g.add_argument("--background", type=_num, default=None,
                   help="reflectance around the tape band")
    p.set_defaults(func=cmd_render)
    return p


# --------------------------------------------------------------------------


FRAME_ONLY = ("lateral_px", "angle_deg", "spots", "scratches", "background")

#: the demo trajectories' options and their defaults
DEMO_OPTIONS = {"length_mm": 100.0, "v_max": 50.0, "accel": 200.0, "fps": 30.0,
                "exposure_ms": 2.0, "dwell_s": 0.0}


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _check_scenario(a) -> None:
    """The options of a trajectory scenario (RenderError naming the option)."""
    for name in DEMO_OPTIONS:
        if getattr(a, name) is not None:
            raise RenderError(f"{_flag(name)} is for the demo trajectories "
                              f"({', '.join(fr.TRAJECTORY_KINDS)}); the scenario "
                              f"{a.trajectory} plans its own motion")
    if a.frames:
        raise RenderError(f"--trajectory {a.trajectory} renders line profiles; 2-D frames of a "
                          f"scenario are not available (leave out --frames)")
    for name, why in (("motion_bits", "follows the speed and the exposure"),
                      ("position_mm", "is the scenario's"),
                      ("dirt", "is drawn on the tape by the scenario")):
        if getattr(a, name) is not None:
            raise RenderError(f"{_flag(name)} conflicts with --trajectory {a.trajectory} "
                              f"(the position, motion blur and dirt of each frame come "
                              f"from the trajectory: {name.replace('_', ' ')} {why})")
    if a.count is not None and a.count < tj.MIN_FRAMES:
        raise RenderError(f"--count must be {tj.MIN_FRAMES} or more for --trajectory "
                          f"{a.trajectory} (got {a.count})")
    if a.count is not None and a.count > 1_000_000:
        raise RenderError(f"--count must be at most 1000000 (got {a.count})")


def _check_args(a) -> None:
    _check_limits(a)
    if a.count is not None and a.count < 1:
        raise RenderError(f"--count must be 1 or more (got {a.count})")
    if a.seed < 0:
        raise RenderError(f"--seed must be 0 or more (got {a.seed})")
    if not a.pitch_mm > 0:
        raise RenderError(f"--pitch-mm must be greater than 0 (got {a.pitch_mm})")
    if a.frames:
        if a.out in (None, "-"):
            raise RenderError("--frames needs -o DIR (an output directory)")
        for name in ("n", "rows"):
            if getattr(a, name) is not None:
                raise RenderError(f"--{name} is for profiles; frames have --width/--height")
        if a.truth is not None:
            raise RenderError("--truth is for profiles; frames get a JSON sidecar each")
        if a.width < 32 or a.height < 1:
            raise RenderError(f"--width must be >= 32 and --height >= 1 "
                              f"(got {a.width} x {a.height})")
        if not a.band_px > 0:
            raise RenderError(f"--band-px must be greater than 0 (got {a.band_px})")
        if a.angle_deg is not None and not abs(a.angle_deg) <= fr.MAX_ANGLE_DEG:
            raise RenderError(f"--angle-deg must be within +-{fr.MAX_ANGLE_DEG:g} "
                              f"(got {a.angle_deg})")
        for name in ("spots", "scratches"):
            v = getattr(a, name)
            if v is not None and v < 0:
                raise RenderError(f"--{name} must be 0 or more (got {v})")
    else:
        for name in FRAME_ONLY:
            if getattr(a, name) is not None:
                raise RenderError(f"--{name.replace('_', '-')} is for frames (add --frames)")
    if a.dirt is not None and not 0 <= a.dirt <= 8:
        raise RenderError(f"--dirt must be in 0..8 (got {a.dirt})")
    if a.blur_bits is not None:
        if a.blur_px is not None:
            raise RenderError("give --blur-px or --blur-bits, not both")
        if not a.blur_bits >= 0:
            raise RenderError(f"--blur-bits must be 0 or more (got {a.blur_bits})")
    if a.trajectory in tj.SCENARIOS:
        _check_scenario(a)
    elif a.trajectory is not None:
        for name, v in DEMO_OPTIONS.items():
            if getattr(a, name) is None:
                setattr(a, name, v)
        if a.motion_bits is not None:
            raise RenderError("--motion-bits conflicts with --trajectory (the motion blur "
                              "follows the speed: set --exposure-ms)")
        if not a.exposure_ms >= 0:
            raise RenderError(f"--exposure-ms must be 0 or more (got {a.exposure_ms})")
        for flag, v in (("--v-max", a.v_max), ("--accel", a.accel), ("--fps", a.fps)):
            if not v > 0:
                raise RenderError(f"{flag} must be greater than 0 (got {v})")
        if not a.dwell_s >= 0:
            raise RenderError(f"--dwell-s must be 0 or more (got {a.dwell_s})")
    if a.standoff_mm is not None and a.focal_px is None:
        raise RenderError("--standoff-mm needs --focal-px")
    if a.tilt_deg is not None and a.focal_px is None:
        raise RenderError("--tilt-deg needs --focal-px")
    if a.focal_px is not None and a.standoff_mm is None and a.tilt_deg is None:
        raise RenderError("--focal-px needs --standoff-mm and/or --tilt-deg")
    if a.standoff_mm is not None and a.ppb is not None:
        raise RenderError("--standoff-mm with --focal-px sets ppb: do not give --ppb")
    if a.tilt_deg is not None and a.tilt is not None:
        raise RenderError("--tilt-deg sets the tilt: do not give --tilt")


#: option -> (test, what it must be), for the envelope options given
LIMITS = {
    "ppb": (lambda v: v > 0, "greater than 0"),
    "blur_px": (lambda v: v >= 0, "0 or more"),
    "motion_bits": (lambda v: v >= 0, "0 or more"),
    "cnr": (lambda v: v > 0, "greater than 0 (inf: no noise)"),
    "tilt": (lambda v: -0.5 < v < 1.0, "in (-0.5, 1)"),
    "distortion": (lambda v: abs(v) < 0.25, "in (-0.25, 0.25)"),
    "level": (lambda v: 0 < v <= 1.0, "in (0, 1]"),
    "gradient": (lambda v: abs(v) < 1.0, "in (-1, 1)"),
    "vignetting": (lambda v: -1.0 < v <= 1.0, "in (-1, 1]"),
    "black": (lambda v: 0 <= v <= 1.0, "in 0..1"),
    "spread_bits": (lambda v: abs(v) < 0.5, "in (-0.5, 0.5)"),
    "depth": (lambda v: 8 <= v <= 16, "in 8..16"),
    "rows": (lambda v: v >= 1, "1 or more"),
    "n": (lambda v: v >= 8, "8 or more"),
}


def _check_limits(a) -> None:
    for name, (ok, what) in LIMITS.items():
        v = getattr(a, name, None)
        if v is not None and not ok(v):
            raise RenderError(f"--{name.replace('_', '-')} must be {what} (got {v:g})")


def _tape(a):
    try:
        degree = sq.check_degree(a.degree)
        if a.poly is not None:
            if not sq.is_primitive(a.poly, degree):
                raise RenderError(f"--poly 0x{a.poly:X} is not a primitive polynomial of "
                                  f"degree {degree}")
            return degree, int(a.poly)
        return degree, int(sq.poly_for_id(degree, a.id or 0))
    except sq.SequenceError as e:
        raise RenderError(str(e)) from None


def _overrides(a, n: int) -> dict:
    """Scene fields fixed by the options (everything else is drawn)."""
    ov = {} if n is None else {"n": int(n)}
    for _flag, name, _typ, _hlp in SCENE_OPTIONS:
        v = getattr(a, name)
        if v is not None:
            ov[name] = v
    if a.rows is not None:
        ov["rows"] = a.rows
    if a.frames:
        ov["rows"] = 1
    if a.reverse is not None:
        ov["reverse"] = bool(a.reverse)
    if a.standoff_mm is not None or a.tilt_deg is not None:
        try:
            ppb, tilt = fr.perspective(a.tilt_deg or 0.0, a.standoff_mm or 1.0, a.focal_px,
                                       a.pitch_mm, 1024 if n is None else n)
        except ValueError as e:
            raise RenderError(str(e)) from None
        if a.standoff_mm is not None:
            ov["ppb"] = ppb
        if a.tilt_deg is not None:
            ov["tilt"] = tilt
    if a.position_mm is not None:
        ov["position_bits"] = a.position_mm / a.pitch_mm
    return ov


def _draw(a, rng, degree, poly, n):
    """One scene (a FrameScene for --frames), drawn or nominal, options applied."""
    ov = _overrides(a, n)
    try:
        if a.nominal:
            sc = render.Scene(degree=degree, poly=poly, pitch_mm=a.pitch_mm, **ov)
        else:
            sc = render.sample_scene(rng, degree=degree, poly=poly, pitch_mm=a.pitch_mm, **ov)
        if a.dirt is not None:
            sc = dataclasses.replace(sc, dirt=render.sample_dirt(rng, a.dirt, sc.n / sc.ppb))
        if a.blur_bits is not None:
            sc = dataclasses.replace(sc, blur_px=a.blur_bits * sc.ppb)
        if not a.frames:
            sc.validate()
            return sc
        if a.nominal:
            fs = fr.frame_around(sc, rng, a.width, a.height, a.band_px,
                                 a.angle_deg or 0.0, a.lateral_px or 0.0, a.spots or 0,
                                 a.scratches or 0,
                                 0.3 if a.background is None else a.background)
        else:
            fs = fr.frame_around(sc, rng, a.width, a.height, a.band_px, a.angle_deg,
                                 a.lateral_px, a.spots, a.scratches, a.background)
        fs.validate()
        return fs
    except (ValueError, TypeError) as e:
        if isinstance(e, (RenderError, sq.SequenceError)):
            raise
        raise RenderError(str(e)) from None


def _items(a, degree, poly, n, period_mm):
    """(scene, noise rng, extra truth fields) of every item, in order."""
    if a.trajectory is None:
        count = a.count or 1
        for i in range(count):
            rng = np.random.default_rng([a.seed, i])
            yield _draw(a, rng, degree, poly, n), rng, {"index": i}
        return
    start = 1000.0 if a.position_mm is None else a.position_mm
    try:
        pts = fr.trajectory(a.trajectory, a.length_mm, a.v_max, a.accel, a.fps, start, a.dwell_s)
    except ValueError as e:
        raise RenderError(str(e)) from None
    lo = min(start, start + a.length_mm)
    hi = max(start, start + a.length_mm)
    if lo < 0 or hi >= period_mm:
        raise RenderError(f"the move {lo:g}..{hi:g} mm leaves the tape (0..{period_mm:g} mm)")
    if a.count is not None:
        pts = pts[:a.count]
    base = _draw(a, np.random.default_rng([a.seed, 0]), degree, poly, n)
    for p in pts:
        mb = fr.motion_bits(p.velocity_mm_s, a.exposure_ms / 1000.0, a.pitch_mm)
        if a.frames:
            item = dataclasses.replace(base, scene=dataclasses.replace(
                base.scene, position_bits=p.position_mm / a.pitch_mm, motion_bits=mb))
        else:
            item = dataclasses.replace(base, position_bits=p.position_mm / a.pitch_mm,
                                       motion_bits=mb)
        try:
            item.validate()
        except ValueError as e:
            raise RenderError(f"frame {p.index} (t = {p.t_s:.3f} s): {e}") from None
        yield item, np.random.default_rng([a.seed, 1, p.index]), {
            "index": p.index, "t_s": p.t_s, "velocity_mm_s": p.velocity_mm_s,
            "accel_mm_s2": p.accel_mm_s2, "exposure_ms": a.exposure_ms}


def cmd_render(args, out: TextIO) -> int:
    a = args
    _check_args(a)
    degree, poly = _tape(a)
    period = (1 << degree) - 1
    period_mm = period * a.pitch_mm
    if a.position_mm is not None and not 0 <= a.position_mm < period_mm:
        raise RenderError(f"--position-mm must be in 0..{period_mm:g} for degree {degree} at "
                          f"pitch {a.pitch_mm:g} mm (got {a.position_mm:g})")
    # n None: drawn by sample_scene (log-uniform 128..4096; nominal: 1024)
    n = a.width if a.frames else a.n
    if n is None and a.tilt_deg is not None:
        n = 1024                    # the perspective tilt depends on n
    _check_outputs(a)
    if a.trajectory in tj.SCENARIOS:
        return _render_scenario(a, degree, poly, n, out)
    if a.frames:
        return _render_frames(a, degree, poly, n, period_mm, out)
    return _render_profiles(a, degree, poly, n, period_mm, out)


class _Named:
    """A file whose write and close failures name it (PlimError, exit status 1)."""

    def __init__(self, f, path):
        self.f, self.path = f, path

    def write(self, text: str) -> None:
        try:
            self.f.write(text)
        except OSError as e:
            raise write_error(self.path, e) from None

    def close(self) -> None:
        try:
            self.f.close()
        except OSError as e:
            raise write_error(self.path, e) from None


def _open(path):
    try:
        return open(path, "w")
    except OSError as e:
        raise write_error(path, e) from None


def _render_scenario(a, degree, poly, n, out) -> int:
    """A trajectory scenario: profiles with t= tokens, the truth as JSON lines."""
    ov = _overrides(a, n)
    if a.blur_bits is not None:
        if "ppb" not in ov:
            raise RenderError("--blur-bits with --trajectory needs --ppb (the sensor's pixels "
                              "per bit are drawn otherwise)")
        ov["blur_px"] = a.blur_bits * ov["ppb"]
    try:
        traj = tj.make(a.trajectory, a.seed, a.count or tj.DEFAULT_FRAMES, degree=degree,
                       poly=poly, pitch_mm=a.pitch_mm, nominal=a.nominal, **ov)
    except (ValueError, TypeError) as e:
        raise RenderError(str(e)) from None
    to_stdout = a.out in (None, "-")
    truth_path = _truth_path(a)
    header = traj.describe() + (f"; truth in {truth_path}" if truth_path else "")
    f = t = None
    try:
        f = out if to_stdout else _Named(_open(a.out), a.out)
        t = _Named(_open(truth_path), truth_path) if truth_path else None
        count = traj.write(f, t, header="plim render --trajectory: " + header)
    finally:
        for h in (t, f):
            if isinstance(h, _Named):
                h.close()
    if not to_stdout:
        out.write(f"plim render: wrote {count} profile(s) of trajectory {a.trajectory} "
                  f"(seed {a.seed}, {traj.rate_hz:.4g} fps, "
                  f"{(traj.t_us[-1] - traj.t_us[0]) * 1e-6:.3f} s) to {a.out}"
                  + (f", truth to {truth_path}" if truth_path else "") + "\n")
    return 0


def _truth_path(a):
    """The ground-truth file of profiles (None on standard output)."""
    if a.truth is not None or a.out in (None, "-"):
        return a.truth
    p = Path(a.out)
    return str(p.with_name(p.stem + ".truth.jsonl"))


def _check_outputs(a) -> None:
    """Before rendering: every output's directory exists (RenderError, exit 2)."""
    if a.frames:
        d = Path(a.out)
        if d.exists() and not d.is_dir():
            raise RenderError(f"-o {d}: not a directory (frames go into a directory)")
        return
    for flag, path in (("-o", a.out), ("--truth", _truth_path(a))):
        if path in (None, "-"):
            continue
        parent = Path(path).resolve().parent
        if not parent.is_dir():
            raise RenderError(f"{flag} {path}: cannot write: no directory {parent}")
        if Path(path).is_dir():
            raise RenderError(f"{flag} {path}: is a directory")


def _render_profiles(a, degree, poly, n, period_mm, out) -> int:
    to_stdout = a.out in (None, "-")
    truth_path = _truth_path(a)
    items = [(sc, render.render_profile(sc, rng), extra)
             for sc, rng, extra in _items(a, degree, poly, n, period_mm)]
    try:
        f = out if to_stdout else open(a.out, "w")
    except OSError as e:
        raise write_error(a.out, e) from None
    try:
        f.write(f"# plim render: {len(items)} profile(s), seed {a.seed}"
                + (f", truth in {truth_path}" if truth_path else "") + "\n")
        for _sc, prof, _extra in items:
            f.write(" ".join(map(str, prof.tolist())) + "\n")
    except OSError as e:
        if to_stdout:
            raise
        raise write_error(a.out, e) from None
    finally:
        if not to_stdout:
            f.close()
    if truth_path:
        try:
            with open(truth_path, "w") as t:
                for sc, _prof, extra in items:
                    rec = dict(extra)
                    rec.update(sc.truth())
                    rec["scene"] = sc.to_json()
                    t.write(json.dumps(rec) + "\n")
        except OSError as e:
            raise write_error(truth_path, e) from None
    if not to_stdout:
        out.write(f"plim render: wrote {len(items)} profile(s) to {a.out}, truth to "
                  f"{truth_path}\n")
    return 0


def _render_frames(a, degree, poly, n, period_mm, out) -> int:
    d = Path(a.out)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PlimError(f"-o {d}: cannot create the directory: {e.strerror or e}") from None
    count = 0
    target = d / "truth.jsonl"
    try:
        with open(target, "w") as index:
            for fs, rng, extra in _items(a, degree, poly, n, period_mm):
                frame = fr.render_frame(fs, rng)
                name = f"{a.prefix}{extra['index']:04d}.{a.format}"
                target = d / name
                fr.write_frame(target, frame)
                rec = {"file": name}
                rec.update(extra)
                rec.update(fs.truth())
                rec["scene"] = fs.to_json()
                target = (d / name).with_suffix(".json")
                fr.write_truth(target, rec)
                target = d / "truth.jsonl"
                index.write(json.dumps(rec) + "\n")
                count += 1
    except OSError as e:
        raise write_error(target, e) from None
    out.write(f"plim render: wrote {count} frame(s) to {d} ({a.format.upper()}, truth beside "
              f"each as .json and in {d / 'truth.jsonl'})\n")
    return 0

