"""Synthetic PLIM line profiles with exact ground truth (docs/conventions.md sections 2-4).

The renderer is a model of the physics, not of any detector: the printed
tape is a piecewise-constant reflectance (ink spread and dirt included), the
tape moves during the exposure (motion box), the lens maps it onto the sensor
(tilt and radial distortion), the optics blur it (Gaussian), the illumination
shades it, and each pixel integrates what falls on it; then noise and
quantisation. Nothing here knows how a detector works.

Geometry (all exact):

* sample i integrates sensor coordinate [i, i+1); the reference point is
  u_c = N/2;
* bit k of the sequence occupies tape coordinate [k, k+1) (bits; mm = bits *
  pitch); bit 1 = black (reflectance ``black``), bit 0 = white (1);
* sensor -> tape: d = u - N/2, x = d (1 + kappa (d/(N/2))^2) (radial
  distortion, kappa = ``distortion``), t = x / (ppb (1 + beta x)) with
  beta = (sqrt(1+tilt) - 1)/(N/2) (projective tilt: local pixels per bit
  ppb (1+tilt) at the right end, exactly ppb at the reference point),
  T = position_bits + t forward, position_bits - t reverse.

Pixel integration is exact up to the optical blur: the sensor is cut into
``OVERSAMPLE`` fine cells per pixel, and each fine cell gets the exact mean of
the motion-blurred reflectance over its tape interval (computed in closed form
from the reflectance's breakpoints: the mean over a cell of the box-blurred
reflectance is the reflectance weighted by a trapezoid, the convolution of
the two boxes). The Gaussian is applied on the fine grid (rendered with a
margin beyond [0, N) so the ends are right), then the illumination, then the
os fine cells of each pixel are averaged.

Positions outside [0, period) wrap around the sequence's period (a tape
printed for longer than one period repeats).

Stretches (for trajectories, plim.trajectory), given like dirt relative to
position_bits in tape coordinate bits, replace the printed reflectance over
[lo, hi) before the dirt goes on: ``foreign`` (lo, hi, shift) prints there the
code of tape coordinate T + shift (a stretch printed for another position;
shift need not be whole bits), ``blank`` (lo, hi, value) a plain surface of
reflectance ``value`` (no tape: a joint, a lifted sensor).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Dict, Tuple

import numpy as np

from .sequence import Sequence

OVERSAMPLE = 16          # fine cells per pixel
DIRT_EDGE_BITS = 0.2     # width of a dirt blob's soft edge (linear ramp)
DIRT_EDGE_STEPS = 8      # the ramp is printed as this many equal steps
FULL_SCALE = 65535

#: docs/conventions.md section 4, name -> (lo, hi), inclusive.
ENVELOPE: Dict[str, Tuple[float, float]] = {
    "n": (128, 4096),
    "ppb": (2.5, 12.0),
    "bits_in_view": (32.0, math.inf),       # n / ppb
    "tilt": (-0.02, 0.02),                  # local scale change at the ends
    "distortion": (-0.02, 0.02),            # displacement at the ends, relative
    "blur_px": (0.0, 1.5),                  # Gaussian sigma, pixels
    "blur_bits": (0.0, 0.35),               # Gaussian sigma, bits (blur_px / ppb)
    "motion_bits": (0.0, 0.5),
    "level": (0.1, 0.9),
    "gradient": (-0.25, 0.25),
    "vignetting": (-0.15, 0.0),
    "black": (0.0, 0.4),
    "spread_bits": (-0.15, 0.15),
    "cnr": (10.0, math.inf),
    "dirt_blobs": (0, 2),
    "dirt_width_bits": (0.0, 3.0),          # each blob
    "dirt_fraction": (0.0, 0.15),           # total dirt width / bits in view
    "depth": (8, 16),
    "rows": (1, 257),                       # rows * (2**depth - 1) <= 65535
}


# --------------------------------------------------------------------------
# Scene


@dataclass
class Scene:
    """Everything that determines a rendered profile (besides the noise seed)."""

    n: int = 1024
    ppb: float = 6.0
    position_bits: float = 30000.25
    reverse: bool = False
    tilt: float = 0.0
    distortion: float = 0.0
    blur_px: float = 0.0
    motion_bits: float = 0.0
    level: float = 0.5
    gradient: float = 0.0
    vignetting: float = 0.0
    black: float = 0.1
    spread_bits: float = 0.0
    cnr: float = float("inf")
    # (center relative to position_bits in tape coordinate, width_bits, value)
    dirt: tuple = ()
    # (lo, hi, value) relative to position_bits: no tape there, a plain surface
    blank: tuple = ()
    # (lo, hi, shift) relative to position_bits: the code of T + shift there
    foreign: tuple = ()
    depth: int = 16
    rows: int = 1
    degree: int = 16
    poly: int = 0x1002D
    pitch_mm: float = 1.0

    # -- ground truth -------------------------------------------------------
    def truth(self) -> dict:
        return {
            "position_mm": float(self.position_bits) * float(self.pitch_mm),
            "position_bits": float(self.position_bits),
            "bit_index": int(math.floor(self.position_bits)),
            "direction": "reverse" if self.reverse else "forward",
            "ppb": float(self.ppb),
            "bits_in_view": float(self.n) / float(self.ppb),
        }

    # -- serialisation ------------------------------------------------------
    def to_json(self) -> dict:
        """All fields as plain JSON values (cnr = inf is written as null)."""
        d = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("dirt", "blank", "foreign"):
                v = [[float(x) for x in item] for item in v]
            elif f.name == "cnr":
                v = None if math.isinf(v) else float(v)
            elif f.name in ("n", "depth", "rows", "degree", "poly"):
                v = int(v)
            elif f.name == "reverse":
                v = bool(v)
            else:
                v = float(v)
            d[f.name] = v
        return d

    @classmethod
    def from_json(cls, d: dict) -> "Scene":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown Scene fields: {', '.join(sorted(unknown))}")
        kw = dict(d)
        for name in ("dirt", "blank", "foreign"):
            if name in kw:
                kw[name] = tuple(tuple(float(x) for x in b) for b in kw[name])
        if "cnr" in kw and kw["cnr"] is None:
            kw["cnr"] = float("inf")
        return cls(**kw)

    # -- checks -------------------------------------------------------------
    def validate(self) -> None:
        """ValueError naming the field(s) when the scene cannot be rendered."""
        if not isinstance(self.n, (int, np.integer)) or self.n < 8:
            raise ValueError(f"n must be an integer >= 8 (got {self.n})")
        if not self.ppb > 0:
            raise ValueError(f"ppb must be > 0 (got {self.ppb})")
        if not -0.5 < self.tilt < 1.0:
            raise ValueError(f"tilt must be in (-0.5, 1) (got {self.tilt})")
        if not abs(self.distortion) < 0.25:
            raise ValueError(f"distortion must be in (-0.25, 0.25) (got {self.distortion})")
        if not self.blur_px >= 0:
            raise ValueError(f"blur_px must be >= 0 (got {self.blur_px})")
        if not self.motion_bits >= 0:
            raise ValueError(f"motion_bits must be >= 0 (got {self.motion_bits})")
        if not abs(self.spread_bits) < 0.5:
            raise ValueError(f"spread_bits must be in (-0.5, 0.5) (got {self.spread_bits})")
        if not self.cnr > 0:
            raise ValueError(f"cnr must be > 0 (got {self.cnr})")
        if not isinstance(self.depth, (int, np.integer)) or not 8 <= self.depth <= 16:
            raise ValueError(f"depth must be an integer in 8..16 (got {self.depth})")
        if not isinstance(self.rows, (int, np.integer)) or self.rows < 1:
            raise ValueError(f"rows must be an integer >= 1 (got {self.rows})")
        if self.rows * ((1 << self.depth) - 1) > FULL_SCALE:
            raise ValueError(
                f"rows * (2**depth - 1) must be <= 65535 (rows={self.rows}, "
                f"depth={self.depth}: {self.rows * ((1 << self.depth) - 1)})")
        for b in self.dirt:
            if len(b) != 3 or not b[1] > 0:
                raise ValueError(f"dirt blobs are (center_bits, width_bits > 0, value) (got {b})")
        for name, what in (("blank", "value"), ("foreign", "shift")):
            for b in getattr(self, name):
                if len(b) != 3 or not b[0] < b[1] or not all(map(math.isfinite, b)):
                    raise ValueError(f"{name} stretches are (lo_bits, hi_bits > lo_bits, {what}), "
                                     f"finite (got {b})")


# --------------------------------------------------------------------------
# Geometry


def _beta(scene: Scene) -> float:
    return (math.sqrt(1.0 + scene.tilt) - 1.0) / (scene.n / 2.0)


def _offset(scene: Scene, u: np.ndarray) -> np.ndarray:
    """T(u) - position_bits (signed, direction included)."""
    half = scene.n / 2.0
    d = np.asarray(u, dtype=np.float64) - half
    x = d * (1.0 + scene.distortion * (d / half) ** 2)
    t = x / (scene.ppb * (1.0 + _beta(scene) * x))
    return -t if scene.reverse else t


def tape_coordinate(scene: Scene, u: np.ndarray) -> np.ndarray:
    """The exact tape coordinate T (bits) seen at sensor coordinate u."""
    return scene.position_bits + _offset(scene, u)


# --------------------------------------------------------------------------
# Reflectance: breakpoints and segment values


@functools.lru_cache(maxsize=16)
def _sequence(degree: int, poly: int) -> Sequence:
    return Sequence(degree, poly=poly)


def _bars(scene: Scene, lo: float, hi: float, origin: int):
    """The printed code (ink spread included) covering local [lo, hi]
    (T - origin), as (edges, values): values[0] holds left of edges[0],
    values[j+1] on [edges[j], edges[j+1])."""
    e = float(scene.spread_bits)
    k0 = int(math.floor(lo)) - 2
    k1 = int(math.ceil(hi)) + 3
    seq = _sequence(int(scene.degree), int(scene.poly))
    bits = seq.window((origin + k0) % seq.period, k1 - k0).astype(np.int8)
    # transitions between bit k-1 and bit k, k = k0+1 .. k1-1 (local)
    diff = np.diff(bits)
    j = np.nonzero(diff)[0]
    pos = (k0 + 1 + j).astype(np.float64)
    rising = diff[j] > 0          # white -> black: a black run starts
    edges = np.where(rising, pos - e, pos + e)
    black = float(scene.black)
    vals = np.empty(len(edges) + 1)
    vals[0] = black if bits[0] else 1.0
    vals[1:] = np.where(rising, black, 1.0)
    return edges, vals


def _splice(edges, vals, a: float, b: float, ins_edges, ins_vals):
    """The piecewise-constant (edges, vals) with [a, b) replaced by the
    piecewise-constant (ins_edges, ins_vals)."""
    inner = ins_edges[(ins_edges > a) & (ins_edges < b)]
    out = np.unique(np.concatenate([edges[edges < a], [a], inner, [b], edges[edges > b]]))
    mids = np.empty(len(out) + 1)
    mids[1:-1] = 0.5 * (out[1:] + out[:-1])
    mids[0] = out[0] - 1.0
    mids[-1] = out[-1] + 1.0
    base = vals[np.searchsorted(edges, mids, side="right")]
    ins = ins_vals[np.searchsorted(ins_edges, mids, side="right")]
    return out, np.where((mids >= a) & (mids < b), ins, base)


def _reflectance(scene: Scene, lo: float, hi: float, origin: int):
    """Piecewise-constant reflectance covering local [lo, hi] (T - origin):
    the printed code, the foreign and blank stretches, then the dirt.

    Returns (edges, values): values[0] holds left of edges[0], values[j+1]
    on [edges[j], edges[j+1]).
    """
    edges, vals = _bars(scene, lo, hi, origin)
    local_p = scene.position_bits - origin
    for a, b, shift in scene.foreign:
        a, b = max(local_p + a, lo - 1.0), min(local_p + b, hi + 1.0)
        if a >= b:
            continue
        # the code of T + shift: bars at the whole-bit origin of origin + shift,
        # moved back by its fraction
        o2 = origin + float(shift)
        oi = int(math.floor(o2))
        frac = o2 - oi
        fe, fv = _bars(scene, a + frac, b + frac, oi)
        edges, vals = _splice(edges, vals, a, b, fe - frac, fv)
    for a, b, value in scene.blank:
        a, b = max(local_p + a, lo - 1.0), min(local_p + b, hi + 1.0)
        if a >= b:
            continue
        edges, vals = _splice(edges, vals, a, b, np.empty(0), np.array([float(value)]))

    if scene.dirt:
        s = DIRT_EDGE_BITS
        steps = np.arange(DIRT_EDGE_STEPS + 1) * (s / DIRT_EDGE_STEPS) - s / 2
        extra = []
        local_p = scene.position_bits - origin
        blobs = []
        for c, w, v in scene.dirt:
            a = local_p + c - w / 2.0
            b = local_p + c + w / 2.0
            blobs.append((a, b, float(v)))
            extra.append(a + steps)
            extra.append(b + steps)
        all_edges = np.concatenate([edges] + extra)
        order = np.argsort(all_edges, kind="stable")
        all_edges = all_edges[order]
        # ink value on every new segment: evaluate at segment midpoints
        mids = np.empty(len(all_edges) + 1)
        mids[1:-1] = 0.5 * (all_edges[1:] + all_edges[:-1])
        mids[0] = all_edges[0] - 1.0
        mids[-1] = all_edges[-1] + 1.0
        newvals = vals[np.searchsorted(edges, mids, side="right")]
        for a, b, v in blobs:
            # weight = the hard blob [a, b) averaged over a box of width s
            # (linear ramps across each edge); it is linear between the
            # staircase edges, so its value at a step's midpoint is the step
            w = np.clip(np.minimum(mids + s / 2, b) - np.maximum(mids - s / 2, a), 0.0, None) / s
            newvals = newvals * (1.0 - w) + v * w
        edges, vals = all_edges, newvals
    return edges, vals


def _trapezoid_cdf(x: np.ndarray, big: np.ndarray, small: np.ndarray) -> np.ndarray:
    """CDF at x of the unit-mass convolution of boxes of widths big >= small,
    centred at 0."""
    xp = x + 0.5 * (big + small)
    out = np.empty_like(xp)
    sm = np.maximum(small, 1e-300)
    h = 1.0 / big
    r1 = xp < small
    r3 = xp > big
    r2 = ~(r1 | r3)
    out[r1] = (h * xp * xp / (2.0 * sm))[r1]
    out[r2] = (h * (0.5 * small + (xp - small)))[r2]
    rem = big + small - xp
    out[r3] = (1.0 - h * rem * rem / (2.0 * sm))[r3]
    return np.clip(out, 0.0, 1.0)


def _cell_means(edges: np.ndarray, vals: np.ndarray, ta: np.ndarray,
                tb: np.ndarray, motion: float) -> np.ndarray:
    """Exact mean over each [ta, tb] of the reflectance box-blurred by motion."""
    lo = np.minimum(ta, tb)
    hi = np.maximum(ta, tb)
    c = 0.5 * (lo + hi)
    a = hi - lo
    big = np.maximum(a, motion)
    small = np.minimum(a, motion)
    half = 0.5 * (big + small)
    jl = np.searchsorted(edges, c - half, side="right")
    jr = np.searchsorted(edges, c + half, side="left")
    out = vals[jl].copy()
    count = jr - jl
    kmax = int(count.max()) if len(count) else 0
    idx = np.arange(len(c))
    for k in range(kmax):
        sel = idx[count > k]
        j = jl[sel] + k
        step = vals[j + 1] - vals[j]
        out[sel] += step * (1.0 - _trapezoid_cdf(edges[j] - c[sel], big[sel], small[sel]))
    return out


# --------------------------------------------------------------------------
# Rendering


def _phi_integral(z: np.ndarray) -> np.ndarray:
    """Antiderivative of the standard normal CDF: z Phi(z) + phi(z)."""
    erf = np.vectorize(math.erf, otypes=[np.float64])
    return z * 0.5 * (1.0 + erf(z / math.sqrt(2.0))) + np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)


def _gaussian_kernel(sigma_cells: float) -> np.ndarray:
    """Gaussian of sigma (in cells), truncated at 4 sigma, normalised.

    Taken between cell means: the taps are the Gaussian convolved with the
    unit triangle (box * box of one cell), so a signal that is constant
    within cells is blurred exactly; sigma -> 0 gives the identity.
    """
    if sigma_cells <= 0:
        return np.ones(1)
    r = int(math.ceil(4.0 * sigma_cells))
    x = np.arange(-r, r + 1, dtype=np.float64)
    s = sigma_cells
    k = s * (_phi_integral((x + 1) / s) - 2.0 * _phi_integral(x / s) + _phi_integral((x - 1) / s))
    return k / k.sum()


def illumination(scene: Scene, u: np.ndarray) -> np.ndarray:
    """I(u), full-scale units."""
    u = np.asarray(u, dtype=np.float64)
    n = scene.n
    r = (u - n / 2.0) / (n / 2.0)
    return scene.level * (1.0 + scene.gradient * (u / n - 0.5)) * (1.0 + scene.vignetting * r * r)


def render_clean(scene: Scene) -> np.ndarray:
    """The noiseless profile of one row in full-scale units (float64, length n),
    before quantisation."""
    scene.validate()
    n = int(scene.n)
    os_ = OVERSAMPLE
    kern = _gaussian_kernel(scene.blur_px * os_)
    r = len(kern) // 2
    pad = -(-r // os_) + 1                      # whole pixels of margin
    nf = (n + 2 * pad) * os_
    ub = -pad + np.arange(nf + 1, dtype=np.float64) / os_   # fine-cell boundaries
    origin = int(math.floor(scene.position_bits))
    tb = (scene.position_bits - origin) + _offset(scene, ub)   # local tape coord
    m = float(scene.motion_bits)
    edges, vals = _reflectance(scene, float(tb.min()) - m, float(tb.max()) + m, origin)
    fine = _cell_means(edges, vals, tb[:-1], tb[1:], m)
    if len(kern) > 1:
        fine = np.convolve(fine, kern, mode="valid")        # drops r cells each side
        first = pad * os_ - r
        fine = fine[first:first + n * os_]
    else:
        fine = fine[pad * os_:pad * os_ + n * os_]
    uc = (np.arange(n * os_, dtype=np.float64) + 0.5) / os_
    fine = fine * illumination(scene, uc)
    return fine.reshape(n, os_).mean(axis=1)


def noise_sigma(scene: Scene) -> float:
    """Noise sigma of the summed profile in full-scale units of one row
    (white-black contrast at ``level`` over cnr)."""
    if math.isinf(scene.cnr):
        return 0.0
    return scene.level * (1.0 - scene.black) / scene.cnr


def render_profile(scene: Scene, rng: np.random.Generator | None = None) -> np.ndarray:
    """A rendered profile: uint16, length n, bright = large.

    The profile is the sum of ``rows`` rows, each with its own noise and
    quantised to ``depth`` bits; per-row noise is sigma*sqrt(rows) so that
    the sum has the requested contrast-to-noise ratio.
    """
    clean = render_clean(scene)
    full = float((1 << scene.depth) - 1)
    sigma_row = noise_sigma(scene) * math.sqrt(scene.rows)
    if sigma_row > 0 and rng is None:
        rng = np.random.default_rng()
    total = np.zeros(scene.n, dtype=np.int64)
    for _ in range(scene.rows):
        row = clean
        if sigma_row > 0:
            row = clean + rng.normal(0.0, sigma_row, scene.n)
        total += np.clip(np.rint(row * full), 0, full).astype(np.int64)
    return total.astype(np.uint16)


# --------------------------------------------------------------------------
# Random scenes over the envelope


def _loguniform(rng, lo, hi):
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def sample_dirt(rng: np.random.Generator, count: int, view: float) -> tuple:
    """``count`` dirt blobs over a view of ``view`` bits (docs/conventions.md section 4): each
    0.5..3 bits wide, anywhere in view, dark (0..0.3 of white) or bright
    (0.9..1.1), together at most 15 % of the view."""
    widths = rng.uniform(0.5, 3.0, count)
    limit = 0.15 * view
    if widths.sum() > limit:
        widths *= limit / widths.sum()
    blobs = []
    for w in widths:
        c = float(rng.uniform(-view / 2.0, view / 2.0))
        if rng.random() < 0.5:
            v = float(rng.uniform(0.0, 0.3))
        else:
            v = float(rng.uniform(0.9, 1.1))
        blobs.append((c, float(w), v))
    return tuple(blobs)


def sample_scene(rng: np.random.Generator, degree: int = 16, poly: int = 0x1002D,
                 pitch_mm: float = 1.0, **overrides) -> Scene:
    """A scene drawn uniformly over docs/conventions.md section 4 (see ENVELOPE).

    A keyword in ``overrides`` replaces the drawn value of that field; later
    draws that depend on it (ppb on n, position on n/ppb, blur on ppb, dirt on
    the bits in view, rows on depth) use the replaced value.
    """
    names = {f.name for f in dataclasses.fields(Scene)} - {"degree", "poly", "pitch_mm"}
    unknown = set(overrides) - names
    if unknown:
        raise TypeError(f"unknown Scene fields: {', '.join(sorted(unknown))}")

    def pick(name, value):
        return overrides[name] if name in overrides else value

    per = (1 << degree) - 1
    # a short family's period may not hold the widest views: then n and ppb
    # are drawn from the part of the envelope whose view fits (no change for
    # the position tape, degree 16)
    n_hi = min(4096, int((per - 4) / 1.1 * 12.0))
    n = pick("n", min(n_hi, int(math.floor(_loguniform(rng, 128, n_hi + 1)))))
    ppb_lo = max(2.5, n * 1.1 / (per - 4))
    ppb = pick("ppb", float(rng.uniform(ppb_lo, max(ppb_lo, min(12.0, n / 32.0)))))
    view = n / ppb
    half = 0.55 * view + 2.0
    position = pick("position_bits", float(rng.uniform(half, per - half)))
    reverse = pick("reverse", bool(rng.random() < 0.5))
    tilt = pick("tilt", float(rng.uniform(-0.02, 0.02)))
    distortion = pick("distortion", float(rng.uniform(-0.02, 0.02)))
    blur = pick("blur_px", float(rng.uniform(0.0, min(1.5, 0.35 * ppb))))
    motion = pick("motion_bits", float(rng.uniform(0.0, 0.5)))
    level = pick("level", float(rng.uniform(0.1, 0.9)))
    gradient = pick("gradient", float(rng.uniform(-0.25, 0.25)))
    vignetting = pick("vignetting", float(rng.uniform(-0.15, 0.0)))
    black = pick("black", float(rng.uniform(0.0, 0.4)))
    spread = pick("spread_bits", float(rng.uniform(-0.15, 0.15)))
    cnr = pick("cnr", _loguniform(rng, 10.0, 1000.0))
    u = rng.random()
    count = 0 if u < 0.5 else (1 if u < 0.75 else 2)
    dirt = pick("dirt", sample_dirt(rng, count, view))
    depth = pick("depth", int(rng.choice([8, 10, 12, 16])))
    if depth == 16:
        rows_draw = 1
    else:
        rows_draw = int(rng.integers(1, min(16, FULL_SCALE // ((1 << depth) - 1)) + 1))
    rows = pick("rows", rows_draw)
    return Scene(n=n, ppb=ppb, position_bits=position, reverse=reverse, tilt=tilt,
                 distortion=distortion, blur_px=blur, motion_bits=motion,
                 level=level, gradient=gradient, vignetting=vignetting,
                 black=black, spread_bits=spread, cnr=cnr, dirt=dirt,
                 depth=depth, rows=rows, degree=degree, poly=poly,
                 pitch_mm=pitch_mm)


# --------------------------------------------------------------------------
# Distractors (no tape in view), for false-positive benchmarks

DISTRACTOR_KINDS = ("noise", "photo", "grating", "barcode", "flat")


def _pink(rng, n, alpha=1.0):
    """Zero-mean unit-std noise with a 1/f^alpha power spectrum."""
    f = np.fft.rfftfreq(n)
    f[0] = f[1] if n > 1 else 1.0
    spec = (rng.normal(size=len(f)) + 1j * rng.normal(size=len(f))) / f ** (alpha / 2.0)
    spec[0] = 0.0
    x = np.fft.irfft(spec, n)
    s = x.std()
    return x / s if s > 0 else x


def _blur(x, sigma_px):
    k = _gaussian_kernel(sigma_px)
    if len(k) == 1:
        return x
    r = len(k) // 2
    return np.convolve(np.pad(x, r, mode="edge"), k, mode="valid")


def _pixelate(n, func, os_=8):
    """Pixel means of func evaluated at os_ points per pixel."""
    u = (np.arange(n * os_) + 0.5) / os_
    return func(u).reshape(n, os_).mean(axis=1)


def _to_uint16(x):
    return np.clip(np.rint(np.asarray(x) * FULL_SCALE), 0, FULL_SCALE).astype(np.uint16)


def render_distractor(kind: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """A profile with no tape in it: uint16, length n."""
    n = int(n)
    if n < 1:
        raise ValueError(f"n must be >= 1 (got {n})")
    level = float(rng.uniform(0.1, 0.9))
    if kind == "noise":
        sigma = float(rng.uniform(0.02, 0.25)) * level
        if rng.random() < 0.5:
            x = rng.normal(size=n)
        else:
            x = _pink(rng, n, float(rng.uniform(0.5, 2.0)))
        return _to_uint16(level + sigma * x)
    if kind == "photo":
        nseg = int(rng.integers(1, max(2, n // 64) + 1))
        cuts = np.sort(rng.uniform(0, n, nseg - 1))
        bounds = np.concatenate([[0.0], cuts, [float(n)]])
        u = np.arange(n) + 0.5
        x = np.empty(n)
        for a, b in zip(bounds[:-1], bounds[1:]):
            m = (u >= a) & (u < b)
            base = rng.uniform(0.05, 0.95)
            slope = rng.uniform(-0.5, 0.5) / n
            curve = rng.uniform(-0.3, 0.3)
            mid = 0.5 * (a + b)
            w = max(b - a, 1.0)
            x[m] = base + slope * (u[m] - mid) + curve * ((u[m] - mid) / w) ** 2
        x += float(rng.uniform(0.0, 0.08)) * _pink(rng, n, float(rng.uniform(1.0, 2.0)))
        for _ in range(int(rng.integers(0, 4))):
            c = rng.uniform(0, n)
            w = rng.uniform(1.0, 15.0)
            x += rng.uniform(0.2, 0.8) * np.exp(-0.5 * ((u - c) / w) ** 2)
        x = _blur(np.clip(x, 0.0, 1.0), float(rng.uniform(0.5, 3.0)))
        x = x * level / max(x.mean(), 1e-3) * rng.uniform(0.8, 1.2)
        return _to_uint16(x + rng.normal(0.0, rng.uniform(0.001, 0.02), n))
    if kind == "grating":
        period = float(rng.uniform(2.5, 24.0))
        duty = float(rng.uniform(0.2, 0.8))
        phase = float(rng.uniform(0.0, period))
        lo = float(rng.uniform(0.0, 0.5))
        x = _pixelate(n, lambda u: np.where(((u + phase) % period) < duty * period, lo, 1.0))
        x = _blur(x, float(rng.uniform(0.0, min(2.0, 0.15 * period))))
        x = x * level * (1.0 + rng.uniform(-0.2, 0.2) * (np.arange(n) / n - 0.5))
        return _to_uint16(x + rng.normal(0.0, level * (1 - lo) / _loguniform(rng, 10, 1000), n))
    if kind == "barcode":
        module = float(rng.uniform(1.5, 6.0))
        quiet = 10.0 * module
        avail = max(n - 2 * quiet, module)
        widths = []
        total = 0
        target = rng.uniform(0.3, 1.0) * avail / module
        while total < target or len(widths) % 2 == 0:   # odd count: bar first and last
            w = int(rng.integers(1, 5))
            widths.append(w)
            total += w
        edges = np.concatenate([[0], np.cumsum(widths)]) * module
        start = quiet + rng.uniform(0.0, max(avail - edges[-1], 0.0))
        edges = edges + start
        lo = float(rng.uniform(0.0, 0.4))

        def bars(u):
            j = np.searchsorted(edges, u, side="right") - 1
            inside = (j >= 0) & (j < len(widths)) & (j % 2 == 0)
            return np.where(inside, lo, 1.0)

        x = _pixelate(n, bars)
        x = _blur(x, float(rng.uniform(0.0, min(1.5, 0.35 * module))))
        x = x * level * (1.0 + rng.uniform(-0.25, 0.25) * (np.arange(n) / n - 0.5))
        return _to_uint16(x + rng.normal(0.0, level * (1 - lo) / _loguniform(rng, 10, 1000), n))
    if kind == "flat":
        return _to_uint16(level + rng.normal(0.0, float(rng.uniform(0.0005, 0.01)), n))
    raise ValueError(f"kind must be one of {', '.join(DISTRACTOR_KINDS)} (got {kind!r})")
