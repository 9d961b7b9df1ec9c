"""The simulated axis of ``plim-sensor --source sim[:k=v,...]``, host side.

The firmware's simulated axis (``firmware/board/linux/source_sim.c``) renders
line profiles of a tape moving back and forth under the sensor. This module
mirrors what the host needs to know the truth behind those frames: the
argument parser (same keys, defaults, ranges and checks) and the trajectory.

Trajectory: frame ``seq`` (0, 1, 2, ...) is taken at t = seq / rate_hz seconds
(the middle of its exposure) and shows the tape at

    position_mm(t) = start_mm + amp_mm * sin(2 pi t / period_s),

the tape coordinate under the reference point (docs/conventions.md section 3), that is
position_mm * 1000 / pitch_um bits.

Keys (all optional):

==============  ========  ==========================================
key             default   range
==============  ========  ==========================================
n               1024      128..4096 (integer), samples per profile
ppb             5         2.5..12, pixels per bit
start_mm        1000      centre of travel (the travel check rules)
amp_mm          50        0..100000, half travel
period_s        10        0.1..3600, one back-and-forth cycle
degree          16        7..24 (integer), sequence family
id              0         0..IDs held by the firmware tables - 1
pitch_um        1000      1..100000, bit pitch
reverse         0         0 or 1, sensor mounted reverse
cnr             60        5..1e6, white-black contrast over noise sigma
blur            0.3       0..1, Gaussian sigma in bits
level           0.6       0.1..0.95, white level, fraction of 65535
black           0.2       0..0.6, reflectance of a '1' bit
exposure_us     500       0..100000
seed            1         0..2^64-1 (integer), noise seed
==============  ========  ==========================================

Numbers are plain decimals (``[+-]digits[.digits][e[+-]digits]``, integers
without fraction or exponent), as the firmware accepts them. Empty items
(a trailing comma) are skipped; a repeated key takes its last value.
"""

from __future__ import annotations

import math
import re
from typing import Dict, Tuple, Union

Number = Union[int, float]

_INT = re.compile(r"[+-]?[0-9]+\Z")
_REAL = re.compile(r"[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?\Z")

#: key -> (kind, default, low, high, range as printed); low > high: no range.
KEYS: Dict[str, Tuple[str, Number, float, float, str]] = {
    "n": ("int", 1024, 128, 4096, "128..4096"),
    "ppb": ("real", 5.0, 2.5, 12, "2.5..12"),
    "start_mm": ("real", 1000.0, 1, 0, "any, the travel on the tape"),
    "amp_mm": ("real", 50.0, 0, 100000, "0..100000"),
    "period_s": ("real", 10.0, 0.1, 3600, "0.1..3600"),
    "degree": ("int", 16, 7, 24, "7..24"),
    "id": ("int", 0, 0, 1e9, "0..family size - 1"),
    "pitch_um": ("real", 1000.0, 1, 100000, "1..100000"),
    "reverse": ("int", 0, 0, 1, "0|1"),
    "cnr": ("real", 60.0, 5, 1e6, "5..1e6"),
    "blur": ("real", 0.3, 0, 1, "0..1"),
    "level": ("real", 0.6, 0.1, 0.95, "0.1..0.95"),
    "black": ("real", 0.2, 0, 0.6, "0..0.6"),
    "exposure_us": ("real", 500.0, 0, 100000, "0..100000"),
    "seed": ("u64", 1, 0, 2.0**64 - 1, "0..2^64-1"),
    "dirt": ("real", 0.0, 0, 0.15, "0..0.15"),
}

#: IDs the firmware tables hold per degree (plim_seq_shipped_ids): whole
#: families for 7..10 and 16, ID 0 for every other degree.
SHIPPED_IDS = {7: 18, 8: 16, 9: 48, 10: 60, 16: 2048}


def defaults() -> Dict[str, Number]:
    """The parameters with every key at its default."""
    return {k: v[1] for k, v in KEYS.items()}


def _value(key: str, text: str) -> Number:
    kind, _def, lo, hi, rng = KEYS[key]
    if kind == "u64":
        if not _INT.match(text) or text.startswith("-"):
            raise ValueError(f"sim: {key}={text}: not an integer in {rng}")
        v = int(text)
        if v > 2**64 - 1:
            raise ValueError(f"sim: {key}={text}: out of range {rng}")
        return v
    if kind == "int":
        if not _INT.match(text):
            raise ValueError(f"sim: {key}={text}: not an integer (range {rng})")
        v: Number = int(text)
    else:
        if not _REAL.match(text):
            raise ValueError(f"sim: {key}={text}: not a number (range {rng})")
        v = float(text)
    if not math.isfinite(v) or (lo <= hi and not lo <= v <= hi):
        raise ValueError(f"sim: {key}={text}: out of range {rng}")
    return v


def travel_bits(params: Dict[str, Number]) -> Tuple[float, float]:
    """Tape coordinates (bits) the whole travel can show: the view (n / ppb
    bits) about the lowest and highest position, widened by the motion in
    half an exposure at the peak speed."""
    bits_per_mm = 1000.0 / params["pitch_um"]
    view = 0.5 * params["n"] / params["ppb"]
    speed = params["amp_mm"] * 2.0 * math.pi / params["period_s"]
    motion = 0.5 * speed * params["exposure_us"] * 1e-6 * bits_per_mm
    lo = (params["start_mm"] - params["amp_mm"]) * bits_per_mm - view - motion
    hi = (params["start_mm"] + params["amp_mm"]) * bits_per_mm + view + motion
    return lo, hi


def check(params: Dict[str, Number]) -> None:
    """The checks beyond single ranges (ValueError naming the keys): the ID
    is one the firmware holds for the degree, and the travel stays on the
    tape, 0 .. 2^degree - 1 bits."""
    degree = int(params["degree"])
    ids = SHIPPED_IDS.get(degree, 1)
    if not 0 <= params["id"] < ids:
        extra = " (the firmware tables hold ID 0 only for this degree)" if ids == 1 else ""
        raise ValueError(f"sim: id={params['id']}: out of range 0..{ids - 1} "
                         f"for degree={degree}{extra}")
    lo, hi = travel_bits(params)
    period = 2**degree - 1
    if lo < 0.0 or hi > period:
        raise ValueError(
            f"sim: travel off the tape: start_mm={params['start_mm']:g} "
            f"amp_mm={params['amp_mm']:g} (pitch_um={params['pitch_um']:g}, "
            f"n={params['n']}, ppb={params['ppb']:g}) needs tape bits {lo:.1f}..{hi:.1f}, "
            f"the tape (degree={degree}) has 0..{period}")


def parse_spec(arg: str) -> Dict[str, Number]:
    """Parse the text after ``sim:`` (``"k=v,k=v"``, ``""`` for all defaults)
    into a dict of every key (ints for n, degree, id, reverse, seed; floats
    for the rest). Raises ValueError naming the key for an unknown key, a
    malformed or out-of-range value, an ID the firmware lacks or a travel
    off the tape, as the firmware's plim_src_sim_open() does."""
    params = defaults()
    for item in (arg or "").split(","):
        item = item.strip()
        if not item:
            continue
        if "=" not in item:
            raise ValueError(f"sim: '{item}' is not key=value")
        key, text = (part.strip() for part in item.split("=", 1))
        if key not in KEYS:
            raise ValueError(f"sim: unknown key '{key}' (keys: {', '.join(KEYS)})")
        params[key] = _value(key, text)
    check(params)
    return params


def true_position_mm(seq: int, rate_hz: float, params: Dict[str, Number]) -> float:
    """The tape coordinate (mm) under the reference point in frame ``seq`` of
    a simulated axis run at ``rate_hz``: start_mm + amp_mm sin(2 pi t /
    period_s) at t = seq / rate_hz, the middle of the frame's exposure.
    ``params`` as from parse_spec() (missing keys take their defaults)."""
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be > 0 (got {rate_hz})")
    p = {**defaults(), **params}
    t = seq / rate_hz
    return p["start_mm"] + p["amp_mm"] * math.sin(2.0 * math.pi * t / p["period_s"])


def true_position_bits(seq: int, rate_hz: float, params: Dict[str, Number]) -> float:
    """true_position_mm() in bits of the tape (mm * 1000 / pitch_um)."""
    p = {**defaults(), **params}
    return true_position_mm(seq, rate_hz, p) * 1000.0 / p["pitch_um"]


def true_direction(params: Dict[str, Number]) -> str:
    """``"reverse"`` when the simulated sensor is mounted reverse
    (reverse=1: tape coordinate falls with sample index), else ``"forward"``."""
    return "reverse" if params.get("reverse", 0) else "forward"
