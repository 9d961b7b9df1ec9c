"""Trajectories: line profiles of one sensor on one moving axis, in time
order, with exact truth (docs/conventions.md section 8).

A trajectory is drawn from a named scenario and a seed (``make``): the sensor
(plim.render.sample_scene over docs/conventions.md section 4: N, pixels per
bit, blur, illumination, noise...; the same for every frame), a motion, the
frame times, the tape's own features and the faults. Each frame is then
rendered by plim.render.render_profile with the position and the motion blur
of its exposure and the tape features in its view.

Motion (section 8.3). The axis moves in straight moves between targets
inside a travel range: constant acceleration up to a speed limit, cruise,
constant deceleration to rest at the target (a trapezoid; a move that starts
moving away from its target, or too fast to stop before it, first stops);
between moves a dwell, or none (a reversal at full acceleration). So the
position is piecewise quadratic in time and exact at any instant, |speed| <=
v_max <= 10 m/s and |acceleration| <= a_max <= 20 m/s^2 (outside the envelope
in the overspeed scenario only). A kidnap starts a new motion, elsewhere,
while the sensor is lifted.

Frames. Frame rate 25..2000 fps; frame k of the nominal schedule ends its
exposure at ``t_us = round((k + 1) * 1e6 / rate) + exposure_us`` (integer
microseconds). Dropped frames and stalls leave nominal frames out: a single
dropped frame, or a stall in which the time from one frame to the next is at
most 200 ms. The exposure is the same for all frames: at most 1 ms, at most
90 % of the frame period, and short enough that the fastest planned speed
blurs at most 0.5 bit (the overspeed scenario keeps the exposure of 10 m/s
and goes faster). The motion blur of a frame is |speed| x exposure at the
middle of the exposure; the path bends from a straight line within an
exposure by at most a T^2 / 8 <= 0.0025 bit (1 mm pitch), which the box
leaves out.

Truth (section 8.2), for frame j, at the middle of its exposure
``t_us - exposure_us / 2`` (the centre of its motion blur, what the profile
shows):

* ``tape_bits``: the axis coordinate under the reference point;
* ``position_bits``: the printed coordinate under the reference point
  (inside a stretch printed for another position: that code's coordinate);
* ``acceptable_bits``: the readings that are right, each the coordinate of
  a code the view holds, at the reference point: the tape's own while any
  of it is in view, and T + shift for every foreign stretch in view; none
  when the view shows no tape (a lifted sensor, a joint wider than the
  view). Not valid is always right.

A reading is *wrong* when it is valid and not within WRONG_BITS (0.5 bit) of
an acceptable coordinate (wrapped around the period).

Tape features (fixed in tape coordinates for the whole trajectory):

* dirt: blobs 0.5..3 bits wide (at most 7.5 % of the view each), dark
  (0..0.3 of white) or bright (0.9..1.1), their centres at least half a view
  plus 3 bits apart, so that no view holds more than 2 blobs or more than
  15 % of its bits in dirt (docs/conventions.md section 4); ``density`` 1
  packs them 1..1.3 times that spacing apart (about 1.5 blobs per view),
  density d spaces them 1/d times further;
* joints: stretches with no tape, 1..50 mm, a plain surface;
* foreign stretches: 8..400 bits printed with the code of another
  coordinate (T + shift: far, thousands of bits, or near, 2..100 bits; on
  the bit grid or off it).

Scenarios (SCENARIOS; each seeded, plan from numpy.random.default_rng([seed,
scenario id, 0]), the noise of frame j from default_rng([seed, scenario id,
1, j])): see SCENARIO_HELP.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, TextIO, Tuple

import numpy as np

from . import render

#: stable order: a scenario's index is part of its seed (append only)
SCENARIOS = ("smooth", "fast", "slow_rate", "fast_rate", "dirty", "gap", "kidnap", "foreign",
             "drops", "overspeed")
SCENARIO_ID = {name: i for i, name in enumerate(SCENARIOS)}

SCENARIO_HELP = {
    "smooth": "back-and-forth moves within the envelope: 25..2000 fps, speed limit "
              "0.01..3 m/s, acceleration 0.2..20 m/s^2, dwells or reversals, light dirt",
    "fast": "near the envelope's corner: 100..2000 fps, 9..10 m/s, 15..20 m/s^2, moving "
            "at speed from the first frame, reversals without dwell",
    "slow_rate": "25 fps, 0.01..1 m/s",
    "fast_rate": "2000 fps (a short trajectory in time), 0.5..10 m/s, 5..20 m/s^2",
    "dirty": "as smooth, dirt on the tape at the full density of docs/conventions.md "
             "section 4 (about 1.5 blobs per view)",
    "gap": "as smooth, 1..3 joints (no tape, 1..50 mm) on the path and 1..2 lifts of the "
           "sensor (no tape in view for at most 50 mm of travel)",
    "kidnap": "as smooth, 1..2 kidnaps: the sensor lifted for 2..8 frames and set down "
              "elsewhere (100 mm..the whole tape away), moving on from there",
    "foreign": "as smooth, 1..3 stretches of 8..400 bits printed for another position "
               "on the path",
    "drops": "as smooth at 100..2000 fps, single dropped frames (0.5..3 % of frames) and "
             "1..3 stalls (up to 200 ms from one frame to the next)",
    "overspeed": "above the envelope: 12..25 m/s with the exposure of 10 m/s (motion blur "
                 "up to 1.25 bit), 500..2000 fps; never wrong, may be not valid",
}

#: docs/conventions.md section 8.3 (and the bits in view of section 4)
MOTION_ENVELOPE = {
    "speed_mm_s": 10000.0,
    "accel_mm_s2": 20000.0,
    "rate_hz": (25.0, 2000.0),
    "motion_bits": 0.5,
    "frame_gap_s": 0.2,          # a stall: at most this from one frame to the next
    "blank_mm": 50.0,            # joints and lifts
    "bits_in_view": 32.0,
}
MAX_EXPOSURE_US = 1000
WRONG_BITS = 0.5
DEFAULT_FRAMES = 500
MIN_FRAMES = 50

#: labels of every frame (all present, booleans)
LABELS = ("lifted", "in_gap", "blank_view", "joint", "foreign", "both", "kidnap", "drop",
          "stall", "overspeed")


# --------------------------------------------------------------------------
# Motion: piecewise constant acceleration


def _uncovered(lo: float, hi: float, spans) -> float:
    """Length of [lo, hi) that none of the spans (a, b, ...) covers."""
    free, edge = 0.0, lo
    for a, b in sorted((max(s[0], lo), min(s[1], hi)) for s in spans if s[1] > lo and s[0] < hi):
        free += max(0.0, a - edge)
        edge = max(edge, b)
    return free + max(0.0, hi - edge)


@dataclass
class Motion:
    """Segments of constant acceleration: segment i starts at t0[i] (s) at
    x0[i] (mm) with speed v0[i] (mm/s) and acceleration a[i] (mm/s^2), and
    lasts until t0[i+1]; the last one lasts for ever. A segment need not
    start where the one before ended (a kidnap)."""

    t0: np.ndarray
    x0: np.ndarray
    v0: np.ndarray
    a: np.ndarray

    def at(self, t) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position mm, speed mm/s, acceleration mm/s^2) at times t (s)."""
        t = np.asarray(t, dtype=np.float64)
        i = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, len(self.t0) - 1)
        dt = t - self.t0[i]
        a = self.a[i]
        return self.x0[i] + self.v0[i] * dt + 0.5 * a * dt * dt, self.v0[i] + a * dt, a

    def to_json(self) -> dict:
        return {k: [float(x) for x in getattr(self, k)] for k in ("t0", "x0", "v0", "a")}


class _Path:
    """Builds a Motion move by move (mm, s)."""

    def __init__(self, t: float, x: float, v: float):
        self.t, self.x, self.v = float(t), float(x), float(v)
        self.segs: List[Tuple[float, float, float, float]] = []

    def seg(self, dur: float, a: float) -> None:
        if dur <= 0:
            return
        self.segs.append((self.t, self.x, self.v, float(a)))
        self.x += self.v * dur + 0.5 * a * dur * dur
        self.v += a * dur
        self.t += dur

    def stop(self, A: float) -> None:
        if self.v != 0.0:
            self.seg(abs(self.v) / A, -math.copysign(A, self.v))
            self.v = 0.0

    def move_to(self, x1: float, V: float, A: float) -> None:
        """To rest at x1: speed limit max(V, current speed), acceleration A."""
        D = x1 - self.x
        s = 1.0 if D >= 0 else -1.0
        u0 = self.v * s
        if u0 < 0 or u0 * u0 / (2 * A) > abs(D):
            self.stop(A)                # moving away, or too fast to stop in time
            D = x1 - self.x
            s = 1.0 if D >= 0 else -1.0
            u0 = 0.0
        d = abs(D)
        if d <= 1e-12:
            return
        vp = max(u0, min(V, math.sqrt((2 * A * d + u0 * u0) / 2)))
        d1 = (vp * vp - u0 * u0) / (2 * A)
        d3 = vp * vp / (2 * A)
        d2 = max(0.0, d - d1 - d3)
        self.seg((vp - u0) / A, s * A)
        if vp > 0:
            self.seg(d2 / vp, 0.0)
        self.seg(vp / A, -s * A)
        self.v = 0.0



def _motion(segs) -> Motion:
    arr = np.array(segs, dtype=np.float64).reshape(-1, 4)
    return Motion(arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy(), arr[:, 3].copy())


def _loguniform(rng, lo, hi) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


@dataclass
class _Drive:
    """How a scenario moves the axis (mm, s)."""

    V: float                # speed limit
    A: float                # acceleration limit
    travel: float           # length of the travel range
    v_frac: Tuple[float, float] = (0.4, 1.0)    # each move's speed limit, fraction of V
    a_frac: Tuple[float, float] = (0.5, 1.0)
    start_speed: Tuple[float, float] = (0.0, 0.0)   # fraction of V at the first frame
    p_reversal: float = 0.5     # no dwell between two moves
    dwell_max: float = 0.5


def _plan(rng, drive: _Drive, lo: float, hi: float, t_start: float, t_end: float,
          x0: Optional[float] = None) -> _Path:
    """Moves inside [lo, hi] from t_start until past t_end."""
    V, A = drive.V, drive.A
    a_min = A * drive.a_frac[0]
    v0 = V * float(rng.uniform(*drive.start_speed))
    sign = 1.0 if rng.random() < 0.5 else -1.0
    stop = v0 * v0 / (2 * a_min)
    if stop > 0.8 * (hi - lo):              # room to stop inside the travel
        v0 = math.sqrt(2 * a_min * 0.8 * (hi - lo))
        stop = v0 * v0 / (2 * a_min)
    if x0 is None:
        x0 = float(rng.uniform(lo, hi - stop)) if sign > 0 else float(rng.uniform(lo + stop, hi))
    path = _Path(t_start, x0, sign * v0)
    first = True
    while path.t < t_end:
        Vm = V * float(rng.uniform(*drive.v_frac))
        Am = A * float(rng.uniform(*drive.a_frac))
        span = hi - lo
        if first and v0 > 0:                # on in the direction of travel, past the stop
            near = path.x + sign * v0 * v0 / (2 * Am)
            far = hi if sign > 0 else lo
            x1 = float(rng.uniform(min(near, far), max(near, far)))
        else:
            m = 0.25 * span
            choices = []
            if path.x - lo >= m:
                choices.append((lo, path.x - m))
            if hi - path.x >= m:
                choices.append((path.x + m, hi))
            if not choices:
                choices = [(lo, lo)] if path.x - lo > hi - path.x else [(hi, hi)]
            a, b = choices[int(rng.integers(len(choices)))]
            x1 = float(rng.uniform(a, b))
        path.move_to(x1, Vm, Am)
        first = False
        if rng.random() >= drive.p_reversal:
            path.seg(float(rng.uniform(0.0, drive.dwell_max)), 0.0)
    return path


# --------------------------------------------------------------------------
# The trajectory


@dataclass
class Trajectory:
    """A drawn trajectory: everything needed to render and judge its frames."""

    scenario: str
    seed: int
    base: render.Scene              # the sensor (position, motion, dirt set per frame)
    rate_hz: float
    exposure_us: int
    v_max_mm_s: float               # the limits the motion was planned with
    a_max_mm_s2: float
    motion: Motion
    t_us: np.ndarray                # end of each frame's exposure (int64)
    missed: np.ndarray              # nominal frames left out just before each frame
    lifted: np.ndarray              # bool: the sensor lifted (no tape in view)
    kidnaps: List[int]              # the first frame after each kidnap's lift
    dirt: np.ndarray                # (k, 3): centre, width (bits), value
    joints: List[Tuple[float, float, float]]     # lo, hi (bits), surface value
    foreign: List[Tuple[float, float, float]]    # lo, hi (bits), shift (bits)
    lift_value: float               # the surface a lifted sensor sees
    density: float                  # dirt density (1 = docs/conventions.md section 4)
    _dirt_lo: np.ndarray = field(default=None, repr=False)

    def __post_init__(self):
        order = np.argsort(self.dirt[:, 0]) if len(self.dirt) else np.zeros(0, dtype=int)
        self.dirt = self.dirt[order].reshape(-1, 3)
        self._dirt_lo = self.dirt[:, 0] if len(self.dirt) else np.zeros(0)

    # -- basics -------------------------------------------------------------
    @property
    def frames(self) -> int:
        return int(len(self.t_us))

    @property
    def pitch_mm(self) -> float:
        return float(self.base.pitch_mm)

    @property
    def pitch_um(self) -> int:
        return int(round(self.base.pitch_mm * 1000.0))

    @property
    def period(self) -> int:
        return (1 << int(self.base.degree)) - 1

    def mid_s(self) -> np.ndarray:
        """The middle of every frame's exposure, s."""
        return (self.t_us.astype(np.float64) - 0.5 * self.exposure_us) * 1e-6

    def kinematics(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position mm, speed mm/s, acceleration mm/s^2) of every frame."""
        return self.motion.at(self.mid_s())

    def noise_seed(self, j: int) -> List[int]:
        return [int(self.seed), SCENARIO_ID[self.scenario], 1, int(j)]

    # -- one frame ----------------------------------------------------------
    def _view(self, sc: render.Scene) -> Tuple[float, float]:
        """Tape coordinates (bits) the samples [0, n) see, the motion included."""
        ends = render.tape_coordinate(sc, np.array([0.0, float(sc.n)]))
        m = 0.5 * sc.motion_bits
        return float(ends.min()) - m, float(ends.max()) + m

    def scene(self, j: int) -> render.Scene:
        """The Scene of frame j (its features relative to its position)."""
        x, v, _a = self.motion.at(self.mid_s()[j])
        p = float(x) / self.pitch_mm
        mb = abs(float(v)) * self.exposure_us * 1e-6 / self.pitch_mm
        sc = dataclasses.replace(self.base, position_bits=p, motion_bits=mb, dirt=(),
                                 blank=(), foreign=())
        lo, hi = self._view(sc)
        lo, hi = lo - 8.0, hi + 8.0             # the blur's margin beyond the samples
        if self.lifted[j]:
            return dataclasses.replace(sc, blank=((lo - p, hi - p, self.lift_value),))
        dirt = ()
        if len(self.dirt):
            i0 = int(np.searchsorted(self._dirt_lo, lo - 2.0))
            i1 = int(np.searchsorted(self._dirt_lo, hi + 2.0))
            dirt = tuple((float(c) - p, float(w), float(val)) for c, w, val in self.dirt[i0:i1]
                         if c + w / 2 > lo and c - w / 2 < hi)
        blank = tuple((a - p, b - p, val) for a, b, val in self.joints if b > lo and a < hi)
        foreign = tuple((a - p, b - p, s) for a, b, s in self.foreign if b > lo and a < hi)
        return dataclasses.replace(sc, dirt=dirt, blank=blank, foreign=foreign)

    def profile(self, j: int, sc: Optional[render.Scene] = None) -> np.ndarray:
        sc = sc or self.scene(j)
        return render.render_profile(sc, np.random.default_rng(self.noise_seed(j)))

    def truth(self, j: int, sc: Optional[render.Scene] = None) -> dict:
        """The truth of frame j (see the module's docstring)."""
        sc = sc or self.scene(j)
        x, v, a = self.motion.at(self.mid_s()[j])
        p = sc.position_bits
        lo, hi = self._view(sc)
        acceptable: List[float] = []
        printed = p
        joint = any(b > lo and a_ < hi for a_, b, _ in self.joints)
        in_joint = any(a_ <= p < b for a_, b, _ in self.joints)
        foreign_in = [(a_, b, s) for a_, b, s in self.foreign if b > lo and a_ < hi]
        if not self.lifted[j]:
            # the tape's own code in view: the view less the joints and foreign stretches
            if _uncovered(lo, hi, self.joints + foreign_in) > 0:
                acceptable.append(p)
            for a_, b, s in foreign_in:
                acceptable.append((p + s) % self.period)
                if a_ <= p < b:
                    printed = (p + s) % self.period
        blank_view = not acceptable
        # bits of printed code in view (the tape's own or another position's):
        # the view less the joints; 0 while lifted
        tape_in_view = 0.0 if self.lifted[j] else _uncovered(lo, hi, self.joints)
        overspeed = (abs(float(v)) > MOTION_ENVELOPE["speed_mm_s"] + 1e-9
                     or sc.motion_bits > MOTION_ENVELOPE["motion_bits"] + 1e-12)
        missed = int(self.missed[j])
        labels = {
            "lifted": bool(self.lifted[j]),
            "in_gap": bool(self.lifted[j] or in_joint),
            "blank_view": bool(blank_view),
            "joint": bool(joint and not self.lifted[j]),
            "foreign": bool(foreign_in) and not bool(self.lifted[j]),
            "both": len(acceptable) >= 2,
            "kidnap": j in self.kidnaps,
            "drop": missed == 1,
            "stall": missed >= 2,
            "overspeed": bool(overspeed),
        }
        pu = self.pitch_um
        return {
            "frame": int(j),
            "t_us": int(self.t_us[j]),
            "dt_us": int(self.t_us[j] - self.t_us[j - 1]) if j > 0 else None,
            "missed": missed,
            "exposure_us": int(self.exposure_us),
            "tape_bits": float(p),
            "position_bits": float(printed),
            "position_um": float(printed) * pu,
            "acceptable_bits": [float(c) for c in acceptable],
            "acceptable_um": [float(c) * pu for c in acceptable],
            "velocity_mm_s": float(v),
            "accel_mm_s2": float(a),
            "motion_bits": float(sc.motion_bits),
            "direction": "reverse" if sc.reverse else "forward",
            "ppb": float(sc.ppb),
            "bits_in_view": float(sc.n) / float(sc.ppb),
            "code_bits_in_view": float(tape_in_view),
            "view_bits": [lo, hi],
            "labels": labels,
            "scenario": self.scenario,
            "seed": int(self.seed),
            "noise_seed": self.noise_seed(j),
            "scene": sc.to_json(),
        }

    # -- files --------------------------------------------------------------
    def describe(self) -> str:
        b = self.base
        dur = (self.t_us[-1] - self.t_us[0]) * 1e-6 if self.frames else 0.0
        return (f"trajectory {self.scenario}, seed {self.seed}: {self.frames} frames at "
                f"{self.rate_hz:.4g} fps over {dur:.3f} s, exposure {self.exposure_us} us, "
                f"speed <= {self.v_max_mm_s / 1000:.3g} m/s, acceleration <= "
                f"{self.a_max_mm_s2 / 1000:.3g} m/s^2; n {b.n}, ppb {b.ppb:.3f} "
                f"({b.n / b.ppb:.1f} bits in view), {'reverse' if b.reverse else 'forward'}; "
                f"dirt blobs {len(self.dirt)} (density {self.density:.2f}), "
                f"joints {len(self.joints)}, foreign stretches {len(self.foreign)}, "
                f"kidnaps {len(self.kidnaps)}, lifted frames {int(self.lifted.sum())}, "
                f"drops {int((self.missed == 1).sum())}, stalls {int((self.missed >= 2).sum())}")

    def records(self):
        """(line, profile, truth) of every frame, in order; line is the
        frame's line number in the text of write()."""
        for j in range(self.frames):
            sc = self.scene(j)
            yield j + 2, self.profile(j, sc), self.truth(j, sc)

    def write(self, out: TextIO, truth: Optional[TextIO] = None, header: str = "") -> int:
        """The profiles in the trajectory text form of docs/conventions.md
        section 8.1 (``t=MICROSECONDS`` then the samples; one comment line
        first), and the truth as JSON lines (one object per frame, with the
        number of its line in ``out``). Returns the number of frames."""
        out.write("# " + (header or self.describe()) + "\n")
        for line, prof, rec in self.records():
            out.write(f"t={rec['t_us']} " + " ".join(map(str, prof.tolist())) + "\n")
            if truth is not None:
                truth.write(json.dumps({"line": line, **rec}) + "\n")
        return self.frames


# --------------------------------------------------------------------------
# Drawing a trajectory


def _schedule(rng, scenario: str, frames: int, rate: float, exposure_us: int):
    """(t_us, missed) of the frames kept, and the nominal period (us)."""
    P = 1e6 / rate
    drop_p = 0.0
    stalls: Dict[int, int] = {}
    if scenario == "drops":
        drop_p = float(rng.uniform(0.005, 0.03))
        most = int(math.floor(MOTION_ENVELOPE["frame_gap_s"] * 1e6 / P + 1e-9)) - 1
        count = int(rng.integers(1, 4)) if frames >= 150 else 1
        for k in rng.choice(np.arange(int(0.1 * frames), int(0.9 * frames)), size=count,
                            replace=False):
            stalls[int(k)] = int(rng.integers(2, most + 1)) if most >= 2 else 1
    t, missed = [], []
    k = 0           # nominal index
    skip = 0
    while len(t) < frames:
        j = len(t)
        if j in stalls and j > 0 and skip == 0:
            skip = stalls.pop(j)
            k += skip
            continue
        if drop_p > 0 and j > 1 and skip == 0 and missed[-1] == 0 and rng.random() < drop_p:
            k += 1
            skip = 1
            continue
        t.append(int(round((k + 1) * P)) + exposure_us)
        missed.append(skip)
        skip = 0
        k += 1
    return np.array(t, dtype=np.int64), np.array(missed, dtype=np.int64), P


def _dirt_on(rng, lo: float, hi: float, view_eff: float, density: float,
             view_bits: float) -> List[Tuple[float, float, float]]:
    """Dirt blobs over tape coordinates [lo, hi] (bits)."""
    if density <= 0:
        return []
    s_min = 0.5 * view_eff + 3.0
    w_max = min(3.0, 0.075 * view_bits)
    out = []
    x = lo + float(rng.uniform(0.0, s_min / density))
    while x < hi:
        w = float(rng.uniform(min(0.5, w_max), w_max))
        v = float(rng.uniform(0.0, 0.3)) if rng.random() < 0.5 else float(rng.uniform(0.9, 1.1))
        out.append((x, w, v))
        x += float(rng.uniform(s_min, 1.3 * s_min)) / density
    return out


def _drive(rng, scenario: str) -> Tuple[_Drive, float, float]:
    """(drive, frame rate, dirt density) of a scenario."""
    smooth_like = scenario in ("smooth", "dirty", "gap", "kidnap", "foreign", "drops")
    if smooth_like:
        V = _loguniform(rng, 50.0 if scenario != "smooth" else 10.0, 3000.0)
        A = _loguniform(rng, 200.0, 20000.0)
        travel = float(rng.uniform(1.5, 4.0)) * V * V / A + float(rng.uniform(5.0, 200.0))
        d = _Drive(V, A, travel)
        rate = _loguniform(rng, 100.0 if scenario == "drops" else 25.0, 2000.0)
        density = 1.0 if scenario == "dirty" else float(rng.uniform(0.0, 0.5))
    elif scenario == "fast":
        V = float(rng.uniform(9000.0, 10000.0))
        A = float(rng.uniform(15000.0, 20000.0))
        d = _Drive(V, A, float(rng.uniform(2.5, 4.0)) * V * V / A, v_frac=(0.9, 1.0),
                   a_frac=(0.9, 1.0), start_speed=(0.8, 1.0), p_reversal=1.0)
        rate = _loguniform(rng, 100.0, 2000.0)
        density = float(rng.uniform(0.0, 0.5))
    elif scenario == "slow_rate":
        V = _loguniform(rng, 10.0, 1000.0)
        A = _loguniform(rng, 200.0, 5000.0)
        d = _Drive(V, A, float(rng.uniform(1.5, 4.0)) * V * V / A + float(rng.uniform(5, 100)))
        rate = 25.0
        density = float(rng.uniform(0.0, 0.5))
    elif scenario == "fast_rate":
        V = _loguniform(rng, 500.0, 10000.0)
        A = _loguniform(rng, 5000.0, 20000.0)
        d = _Drive(V, A, float(rng.uniform(1.5, 4.0)) * V * V / A + 20.0,
                   start_speed=(0.0, 1.0), dwell_max=0.02)
        rate = 2000.0
        density = float(rng.uniform(0.0, 0.5))
    elif scenario == "overspeed":
        V = float(rng.uniform(12000.0, 25000.0))
        A = MOTION_ENVELOPE["accel_mm_s2"]
        d = _Drive(V, A, float(rng.uniform(2.5, 4.0)) * V * V / A, v_frac=(0.95, 1.0),
                   a_frac=(0.9, 1.0), start_speed=(0.9, 1.0), p_reversal=1.0)
        rate = _loguniform(rng, 500.0, 2000.0)
        density = float(rng.uniform(0.0, 0.5))
    else:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)} (got {scenario!r})")
    return d, rate, density


def make(scenario: str, seed: int = 1, frames: int = DEFAULT_FRAMES, degree: int = 16,
         poly: int = 0x1002D, pitch_mm: float = 1.0, nominal: bool = False,
         **scene_overrides) -> Trajectory:
    """The trajectory of a scenario and a seed: ``frames`` frames of the tape
    (degree, poly) at pitch_mm. The sensor is drawn by
    plim.render.sample_scene (``nominal``: plim.render.Scene's defaults);
    ``scene_overrides`` fix Scene fields of the sensor (ppb, n, cnr...).
    ValueError for an unknown scenario, fewer than MIN_FRAMES frames, or a
    tape too short for it."""
    if scenario not in SCENARIO_ID:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)} (got {scenario!r})")
    if not isinstance(frames, (int, np.integer)) or frames < MIN_FRAMES:
        raise ValueError(f"frames must be an integer >= {MIN_FRAMES} (got {frames})")
    for name in ("position_bits", "motion_bits", "dirt", "blank", "foreign"):
        if name in scene_overrides:
            raise ValueError(f"{name} is set by the trajectory, frame by frame")
    rng = np.random.default_rng([int(seed), SCENARIO_ID[scenario], 0])
    kw = dict(scene_overrides, position_bits=1000.0, motion_bits=0.0, dirt=())
    if nominal:
        base = render.Scene(degree=degree, poly=poly, pitch_mm=pitch_mm, **kw)
    else:
        base = render.sample_scene(rng, degree=degree, poly=poly, pitch_mm=pitch_mm, **kw)
    base.validate()
    period = (1 << degree) - 1
    tape_mm = period * pitch_mm
    view = base.n / base.ppb
    view_eff = 1.05 * view + 2.0          # tilt and distortion (+-2 %) and the motion
    margin_mm = (0.55 * view + 80.0) * pitch_mm

    drive, rate, density = _drive(rng, scenario)
    period_us = 1e6 / rate
    # exposure: at most 1 ms and 90 % of the frame period, the planned top
    # speed blurring at most 0.5 bit (overspeed: the top of the envelope's)
    v_blur = (MOTION_ENVELOPE["speed_mm_s"] if scenario == "overspeed" else drive.V)
    e_max = min(float(MAX_EXPOSURE_US), 0.9 * period_us,
                MOTION_ENVELOPE["motion_bits"] * pitch_mm / v_blur * 1e6)
    lo_frac = 0.6 if scenario in ("fast", "overspeed") else 0.3
    exposure = max(1, int(math.floor(e_max * float(rng.uniform(lo_frac, 1.0)))))

    t_us, missed, _P = _schedule(rng, scenario, int(frames), rate, exposure)
    mid = (t_us.astype(np.float64) - 0.5 * exposure) * 1e-6
    t_end = float(mid[-1]) + 1.0

    def travel_range(centre=None):
        L = min(drive.travel, 0.6 * (tape_mm - 2 * margin_mm))
        if L <= 0:
            raise ValueError(f"the tape (degree {degree}, {tape_mm:g} mm) is too short for a "
                             f"trajectory with {view:.0f} bits in view")
        if centre is None:
            lo = float(rng.uniform(margin_mm, tape_mm - margin_mm - L))
        else:
            lo = min(max(centre - L / 2, margin_mm), tape_mm - margin_mm - L)
        return lo, lo + L

    lo, hi = travel_range()
    path = _plan(rng, drive, lo, hi, 0.0, t_end)
    segs = list(path.segs)
    last = path
    ranges = [(lo, hi)]
    lifted = np.zeros(len(t_us), dtype=bool)
    kidnaps: List[int] = []
    n = len(t_us)

    if scenario == "kidnap":
        count = int(rng.integers(1, 3)) if n >= 200 else 1
        starts = sorted(int(k) for k in rng.choice(np.arange(int(0.2 * n), int(0.7 * n)),
                                                   size=count, replace=False))
        starts = [s for i, s in enumerate(starts) if i == 0 or s - starts[i - 1] > 20]
        for s in starts:
            length = int(rng.integers(2, 9))
            e = min(n - 1, s + length)          # the first frame after the lift
            if e <= s:
                continue
            lifted[s:e] = True
            t_jump = 0.5 * (mid[s] + mid[e - 1])
            x_old = float(_motion(segs).at(t_jump)[0])
            while True:
                if rng.random() < 0.5:          # far: anywhere on the tape
                    x_new = float(rng.uniform(margin_mm, tape_mm - margin_mm))
                else:                           # near: 100 mm .. 1 m away
                    x_new = x_old + float(rng.choice([-1.0, 1.0])) * float(
                        rng.uniform(100.0, 1000.0))
                if margin_mm <= x_new <= tape_mm - margin_mm and abs(x_new - x_old) >= 100.0:
                    break
            r = travel_range(x_new)
            x_new = min(max(x_new, r[0]), r[1])
            leg = _plan(rng, dataclasses.replace(drive, start_speed=(0.0, 0.0)), r[0], r[1],
                        t_jump, t_end, x0=x_new)
            segs = [sg for sg in segs if sg[0] < t_jump] + leg.segs
            last = leg
            ranges.append(r)
            kidnaps.append(e)
    motion = _motion(segs + [(last.t, last.x, last.v, 0.0)])     # at rest after the last move
    x_mm, v_mm, _a = motion.at(mid)
    x_bits = x_mm / pitch_mm

    joints: List[Tuple[float, float, float]] = []
    foreign: List[Tuple[float, float, float]] = []

    def on_path(count, width_of):
        """Stretches centred where the sensor is at random frames, apart."""
        out = []
        for _ in range(count * 10):
            if len(out) == count:
                break
            j = int(rng.integers(int(0.1 * n), max(int(0.1 * n) + 1, int(0.9 * n))))
            if lifted[j]:
                continue
            w = width_of()
            c = float(x_bits[j])
            a, b = c - w / 2, c + w / 2
            if all(b + view_eff < a2 or a - view_eff > b2 for a2, b2, _ in out):
                out.append((a, b, j))
        return sorted(out)

    if scenario == "gap":
        for a, b, _j in on_path(int(rng.integers(1, 4)),
                                lambda: float(rng.uniform(1.0, 50.0)) / pitch_mm):
            joints.append((a, b, float(rng.uniform(0.15, 0.8))))
        for _ in range(int(rng.integers(1, 3))):
            s = int(rng.integers(int(0.1 * n), int(0.9 * n)))
            e = s + max(1, min(int(round(float(rng.uniform(0.02, 0.3)) * rate)), n // 10))
            e = min(e, n - 1)
            while e > s + 1 and np.abs(x_mm[s:e] - x_mm[s]).max() > MOTION_ENVELOPE["blank_mm"]:
                e -= 1
            if np.abs(x_mm[s:e] - x_mm[s]).max() <= MOTION_ENVELOPE["blank_mm"]:
                lifted[s:e] = True
    if scenario == "foreign":
        for a, b, _j in on_path(int(rng.integers(1, 4)), lambda: _loguniform(rng, 8.0, 400.0)):
            if rng.random() < 0.5:
                shift = float(rng.integers(2000, period - 2000))
            else:
                shift = float(rng.choice([-1.0, 1.0])) * float(rng.integers(2, 101))
            if rng.random() < 0.5:
                shift += float(rng.uniform(0.05, 0.95))     # off the bit grid
            foreign.append((a, b, shift))

    dirt: List[Tuple[float, float, float]] = []
    for r_lo, r_hi in ranges:
        dirt += _dirt_on(rng, r_lo / pitch_mm - view_eff - 20.0, r_hi / pitch_mm + view_eff + 20.0,
                         view_eff, density, view)
    # no dirt where there is no tape
    dirt = [d for d in dirt if not any(d[0] + d[1] / 2 > a and d[0] - d[1] / 2 < b
                                       for a, b, _ in joints)]
    dirt_arr = np.array(dirt, dtype=np.float64).reshape(-1, 3)
    # overlapping ranges of two legs: keep the spacing rule by dropping any
    # blob too close to the one before
    if len(dirt_arr):
        dirt_arr = dirt_arr[np.argsort(dirt_arr[:, 0])]
        keep = [0]
        for i in range(1, len(dirt_arr)):
            if dirt_arr[i, 0] - dirt_arr[keep[-1], 0] >= 0.5 * view_eff + 3.0:
                keep.append(i)
        dirt_arr = dirt_arr[keep]
    return Trajectory(scenario=scenario, seed=int(seed), base=base, rate_hz=float(rate),
                      exposure_us=int(exposure), v_max_mm_s=float(drive.V),
                      a_max_mm_s2=float(drive.A), motion=motion, t_us=t_us, missed=missed,
                      lifted=lifted, kidnaps=kidnaps, dirt=dirt_arr, joints=joints,
                      foreign=foreign, lift_value=float(rng.uniform(0.1, 0.6)),
                      density=float(density))


# --------------------------------------------------------------------------
# Judging readings


def wrap(d: float, period: int) -> float:
    """d wrapped into (-period/2, period/2]."""
    e = float(d) % period
    return e - period if e > period / 2.0 else e


def error_bits(reading_bits: float, acceptable: List[float], period: int) -> Optional[float]:
    """The reading minus the nearest acceptable coordinate (bits, wrapped);
    None when nothing is acceptable."""
    best = None
    for c in acceptable:
        e = wrap(reading_bits - c, period)
        if best is None or abs(e) < abs(best):
            best = e
    return best


def is_wrong(valid: bool, reading_bits: Optional[float], acceptable: List[float],
             period: int) -> bool:
    """A valid reading not within WRONG_BITS of an acceptable coordinate."""
    if not valid:
        return False
    if reading_bits is None:
        return True
    e = error_bits(reading_bits, acceptable, period)
    return e is None or abs(e) > WRONG_BITS
