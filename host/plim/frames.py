"""Synthetic camera frames (2-D) with exact ground truth (docs/conventions.md sections 2-4).

A frame is W x H pixels; pixel (x, y) covers [x, x+1) x [y, y+1) and the
reference point is the frame centre C = (W/2, H/2) (docs/conventions.md section 3). The tape
is a band of ``band_px`` pixels across, whose centre line runs at
``angle_deg`` to the rows (positive: the line falls to the right, towards
larger y) and passes at the signed perpendicular distance ``lateral_px``
from C (positive: on the larger-y side of C when the angle is 0). With the
axis a = (cos angle, sin angle) and the normal n = (-sin angle, cos angle)

    along(P)  = (P - C) . a                 (pixels along the tape)
    across(P) = (P - C) . n - lateral_px    (pixels from the centre line)

and the foot of the perpendicular from C to the centre line is
F = C + lateral_px n, where along = 0. The tape coordinate of a point is the
1-D model of plim.render applied to the along-axis coordinate, with the
frame width as the profile length N:

    T(P) = render.tape_coordinate(scene(n=W), W/2 + along(P))

so tilt (projective scale change, ``tilt`` at the right end of the frame),
radial lens distortion (``distortion`` at the left and right ends) and the
direction follow exactly the conventions of the line profiles, measured along
the tape axis. The bars are perpendicular to the tape axis. The ground truth
``position_bits`` is T(F), the tape coordinate at the foot of the
perpendicular (docs/conventions.md section 3); in this model it equals T(C) too, because C
and F lie on the same bar line. (The 2-D lens distortion of a real lens
would also bend the band; this model distorts along the tape only.)

Rendering: every pixel is cut into ``supersample`` x ``supersample`` cells.
Each cell is the horizontal segment through its centre row; along that
segment the exact mean of the motion-blurred reflectance (ink spread and
full-band dirt included) is taken in closed form with plim.render's code, so
edge positions are exact and not quantised to the cell grid. The band's
edges are antialiased by coverage. Then, on the cell grid: 2-D dirt spots on
the tape (motion blurred with it), scratches on the window (fixed in the
image), the Gaussian optical blur (cv2.GaussianBlur, with a margin beyond the
frame so the borders are right), illumination (level, gradient along x, radial
vignetting ``vignetting`` at the left/right ends, relative to W/2); then the
cells of each pixel are averaged, and per-pixel Gaussian noise (sigma =
level (1 - black) / cnr, so ``cnr`` is the contrast-to-noise of one pixel)
and quantisation to ``depth`` bits follow. Depths 9..16 are stored in 16-bit
frames with the samples MSB-aligned (value << (16 - depth)), as raw camera
formats do, so every file is an ordinary 8- or 16-bit PGM/PNG.

Perspective from a tilted camera: ``perspective(tilt_deg, standoff_mm,
focal_px, pitch_mm, width)`` gives the (ppb, tilt) of the 1-D model for a
pinhole camera at perpendicular distance ``standoff_mm`` from the tape,
rotated by ``tilt_deg`` about the axis across the tape (the pinhole map is
projective, so the model is exact for it).

``profile_from_frame`` is a simple host-side band sum over given rows (used
by ``plim verify --images`` when a sidecar names the band's rows); it is not
the firmware's frame stage (``plim.native.Detector.run_frame``, as
plim-detect --frame), and it does not correct for rotation: a band off the
centre row, read with horizontal rows, reads lateral_px * tan(angle) pixels
away from the truth.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Tuple, Union

import numpy as np

from . import render
from .render import Scene

DEFAULT_WIDTH = 1280
DEFAULT_HEIGHT = 96
DEFAULT_BAND = 40.0
SUPERSAMPLE = 4
SPOT_EDGE_BITS = 0.2        # soft edge of a dirt spot
MOTION_STEPS = 7            # samples of a dirt spot's motion box
MAX_ANGLE_DEG = 45.0        # the renderer's limit (docs/conventions.md section 3: frames within +-3 degrees)


# --------------------------------------------------------------------------
# Frame scene


@dataclass
class FrameScene:
    """Everything that determines a rendered frame (besides the noise seed).

    ``scene`` holds the tape, optics and illumination (plim.render.Scene);
    its ``n`` is replaced by ``width`` and its ``rows`` by 1.

    spots: 2-D dirt on the tape, (center_bits relative to position_bits in
        tape coordinate, across_px from the centre line, width_bits,
        height_px, reflectance); they move with the tape.
    scratches: thin lines on the window, fixed in the image,
        (x0, y0, x1, y1, width_px, reflectance), image coordinates.
    """

    scene: Scene = field(default_factory=Scene)
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    band_px: float = DEFAULT_BAND
    lateral_px: float = 0.0
    angle_deg: float = 0.0
    background: float = 0.3
    spots: tuple = ()
    scratches: tuple = ()
    supersample: int = SUPERSAMPLE

    # -- derived ------------------------------------------------------------
    def line_scene(self) -> Scene:
        """The 1-D scene along the tape axis (n = width, rows = 1)."""
        return dataclasses.replace(self.scene, n=int(self.width), rows=1)

    def axis(self) -> Tuple[Tuple[float, float], Tuple[float, float]]:
        th = math.radians(self.angle_deg)
        return (math.cos(th), math.sin(th)), (-math.sin(th), math.cos(th))

    def centre(self) -> Tuple[float, float]:
        return self.width / 2.0, self.height / 2.0

    def foot(self) -> Tuple[float, float]:
        """Foot of the perpendicular from the reference point to the centre line."""
        cx, cy = self.centre()
        _, (nx, ny) = self.axis()
        return cx + self.lateral_px * nx, cy + self.lateral_px * ny

    # -- ground truth -------------------------------------------------------
    def truth(self) -> dict:
        sc = self.scene
        t = self.line_scene().truth()
        t.pop("bits_in_view", None)
        fx, fy = self.foot()
        try:
            from .sequence import id_of_poly
            ident = id_of_poly(int(sc.poly), int(sc.degree))
        except Exception:  # noqa: BLE001  (an unknown polynomial: no ID)
            ident = None
        t.update({
            "position_mm": float(sc.position_bits) * float(sc.pitch_mm),
            "pitch_mm": float(sc.pitch_mm),
            "degree": int(sc.degree),
            "id": ident,
            "poly": f"0x{int(sc.poly):X}",
            "lateral_px": float(self.lateral_px),
            "angle_deg": float(self.angle_deg),
            "width": int(self.width),
            "height": int(self.height),
            "reference_px": [self.width / 2.0, self.height / 2.0],
            "foot_px": [fx, fy],
            "depth": int(sc.depth),
            "bits_in_view": float(self.width) / float(sc.ppb),
        })
        return t

    # -- serialisation ------------------------------------------------------
    def to_json(self) -> dict:
        d = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "scene":
                v = self.line_scene().to_json()
            elif f.name in ("spots", "scratches"):
                v = [[float(x) for x in b] for b in v]
            elif f.name in ("width", "height", "supersample"):
                v = int(v)
            else:
                v = float(v)
            d[f.name] = v
        return d

    @classmethod
    def from_json(cls, d: dict) -> "FrameScene":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown FrameScene fields: {', '.join(sorted(unknown))}")
        kw = dict(d)
        if "scene" in kw:
            kw["scene"] = Scene.from_json(kw["scene"])
        for k in ("spots", "scratches"):
            if k in kw:
                kw[k] = tuple(tuple(float(x) for x in b) for b in kw[k])
        return cls(**kw)

    # -- checks -------------------------------------------------------------
    def validate(self) -> None:
        """ValueError naming the field when the frame cannot be rendered."""
        for name in ("width", "height", "supersample"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1 (got {v})")
        if self.width < 8:
            raise ValueError(f"width must be >= 8 (got {self.width})")
        if not self.band_px > 0:
            raise ValueError(f"band_px must be > 0 (got {self.band_px})")
        if not abs(self.angle_deg) <= MAX_ANGLE_DEG:
            raise ValueError(f"angle_deg must be within +-{MAX_ANGLE_DEG:g} (got {self.angle_deg})")
        if not math.isfinite(self.lateral_px):
            raise ValueError(f"lateral_px must be finite (got {self.lateral_px})")
        if not 0.0 <= self.background <= 2.0:
            raise ValueError(f"background must be in 0..2 (got {self.background})")
        for b in self.spots:
            if len(b) != 5 or not (b[2] > 0 and b[3] > 0):
                raise ValueError("spots are (center_bits, across_px, width_bits > 0, "
                                 f"height_px > 0, reflectance) (got {b})")
        for b in self.scratches:
            if len(b) != 6 or not b[4] > 0:
                raise ValueError("scratches are (x0, y0, x1, y1, width_px > 0, "
                                 f"reflectance) (got {b})")
        self.line_scene().validate()


def tape_coordinate(fs: FrameScene, x, y) -> np.ndarray:
    """The exact tape coordinate (bits) at image point(s) (x, y)."""
    (ax, ay), _ = fs.axis()
    cx, cy = fs.centre()
    along = (np.asarray(x, dtype=np.float64) - cx) * ax + (np.asarray(y, dtype=np.float64) - cy) * ay
    return render.tape_coordinate(fs.line_scene(), fs.width / 2.0 + along)


def perspective(tilt_deg: float, standoff_mm: float, focal_px: float,
                pitch_mm: float = 1.0, width: int = DEFAULT_WIDTH) -> Tuple[float, float]:
    """(ppb at the reference point, tilt) of a pinhole camera whose optical
    axis meets the tape at the reference point, at perpendicular distance
    standoff_mm from the tape plane, turned by tilt_deg about the axis across
    the tape (positive: the right end of the view is farther away).

    u = f tan(alpha), X = D tan(phi + alpha) is projective in u:
    X - X0 = (D / f)(1 + tan^2 phi) u / (1 - u tan(phi) / f), which is the
    1-D model with beta = -tan(phi)/f, ppb = f pitch cos^2(phi) / D and
    tilt = (1 + beta W/2)^2 - 1.
    """
    if not standoff_mm > 0 or not focal_px > 0 or not pitch_mm > 0:
        raise ValueError("standoff_mm, focal_px and pitch_mm must be > 0")
    if not abs(tilt_deg) < 60:
        raise ValueError(f"tilt_deg must be within +-60 (got {tilt_deg})")
    phi = math.radians(tilt_deg)
    ppb = focal_px * pitch_mm * math.cos(phi) ** 2 / standoff_mm
    beta = -math.tan(phi) / focal_px
    tilt = (1.0 + beta * width / 2.0) ** 2 - 1.0
    return ppb, tilt


# --------------------------------------------------------------------------
# Rendering


def _segment_distance(px, py, x0, y0, x1, y1):
    dx, dy = x1 - x0, y1 - y0
    ll = dx * dx + dy * dy
    if ll <= 0:
        return np.hypot(px - x0, py - y0)
    t = np.clip(((px - x0) * dx + (py - y0) * dy) / ll, 0.0, 1.0)
    return np.hypot(px - (x0 + t * dx), py - (y0 + t * dy))


def render_clean(fs: FrameScene) -> np.ndarray:
    """The noiseless frame in full-scale units (float64, H x W), before
    quantisation."""
    fs.validate()
    sc = fs.line_scene()
    S = int(fs.supersample)
    W, H = int(fs.width), int(fs.height)
    m = int(math.ceil(4.0 * sc.blur_px)) + 2           # margin, pixels
    nx, ny = (W + 2 * m) * S, (H + 2 * m) * S
    xb = -m + np.arange(nx + 1, dtype=np.float64) / S  # cell boundaries in x
    xc = 0.5 * (xb[:-1] + xb[1:])
    yc = -m + (np.arange(ny, dtype=np.float64) + 0.5) / S
    (ax, ay), (nxv, nyv) = fs.axis()
    cx, cy = fs.centre()

    across = (xc[None, :] - cx) * nxv + (yc[:, None] - cy) * nyv - fs.lateral_px
    cover = np.clip((fs.band_px / 2.0 - np.abs(across)) * S + 0.5, 0.0, 1.0)
    img = np.full((ny, nx), float(fs.background))
    rows = np.nonzero(cover.max(axis=1) > 0)[0]
    if rows.size:
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        sub_cover = cover[r0:r1]
        mask = sub_cover > 0
        origin = int(math.floor(sc.position_bits))
        along_b = (xb[None, :] - cx) * ax + (yc[r0:r1, None] - cy) * ay
        tloc = render.tape_coordinate(sc, W / 2.0 + along_b) - origin
        ta = tloc[:, :-1][mask]
        tb = tloc[:, 1:][mask]
        motion = float(sc.motion_bits)
        lo = float(min(ta.min(), tb.min())) - motion
        hi = float(max(ta.max(), tb.max())) + motion
        edges, vals = render._reflectance(sc, lo, hi, origin)
        tape = render._cell_means(edges, vals, ta, tb, motion)
        if fs.spots:
            tmid = 0.5 * (ta + tb) - (sc.position_bits - origin)
            acr = across[r0:r1][mask]
            offs = (np.linspace(-0.5, 0.5, MOTION_STEPS) * motion) if motion > 0 else np.zeros(1)
            for c, a, wb, hp, v in fs.spots:
                ry = max(hp / 2.0, 1e-9)
                rx = max(wb / 2.0, 1e-9)
                reff = min(rx, ry / sc.ppb)          # bits
                weight = np.zeros_like(tmid)
                for o in offs:
                    rr = np.hypot((tmid - o - c) / rx, (acr - a) / ry)
                    weight += np.clip((1.0 - rr) * reff / SPOT_EDGE_BITS + 0.5, 0.0, 1.0)
                weight /= len(offs)
                tape = tape * (1.0 - weight) + float(v) * weight
        band = img[r0:r1]
        band[mask] = band[mask] * (1.0 - sub_cover[mask]) + tape * sub_cover[mask]
    for x0, y0, x1, y1, wpx, v in fs.scratches:
        pad = wpx / 2.0 + 1.0
        cols = np.nonzero((xc >= min(x0, x1) - pad) & (xc <= max(x0, x1) + pad))[0]
        rws = np.nonzero((yc >= min(y0, y1) - pad) & (yc <= max(y0, y1) + pad))[0]
        if not cols.size or not rws.size:
            continue
        ys, xs = np.meshgrid(yc[rws], xc[cols], indexing="ij")
        d = _segment_distance(xs, ys, x0, y0, x1, y1)
        w = np.clip((wpx / 2.0 - d) * S + 0.5, 0.0, 1.0)
        blk = img[rws[0]:rws[-1] + 1, cols[0]:cols[-1] + 1]
        blk *= (1.0 - w)
        blk += float(v) * w
    if sc.blur_px > 0:
        import cv2
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=sc.blur_px * S, sigmaY=sc.blur_px * S,
                               borderType=cv2.BORDER_REPLICATE)
    r2 = ((xc[None, :] - cx) ** 2 + (yc[:, None] - cy) ** 2) / (W / 2.0) ** 2
    illum = sc.level * (1.0 + sc.gradient * (xc[None, :] / W - 0.5)) * (1.0 + sc.vignetting * r2)
    img = img * illum
    img = img[m * S:(m + H) * S, m * S:(m + W) * S]
    return img.reshape(H, S, W, S).mean(axis=(1, 3))


def quantise(clean: np.ndarray, depth: int, rng: Optional[np.random.Generator] = None,
             sigma: float = 0.0) -> np.ndarray:
    """Noise (sigma, full-scale units) and quantisation to depth bits; uint8
    for depth 8, else uint16 with the samples MSB-aligned."""
    full = float((1 << depth) - 1)
    x = clean
    if sigma > 0:
        if rng is None:
            rng = np.random.default_rng()
        x = clean + rng.normal(0.0, sigma, clean.shape)
    q = np.clip(np.rint(x * full), 0, full)
    if depth <= 8:
        return q.astype(np.uint8)
    return (q.astype(np.uint16) << (16 - depth)).astype(np.uint16)


def render_frame(fs: FrameScene, rng: Optional[np.random.Generator] = None) -> np.ndarray:
    """A rendered frame: H x W, uint8 (depth 8) or uint16 (depth 9..16,
    MSB-aligned), bright = large."""
    clean = render_clean(fs)
    sc = fs.scene
    return quantise(clean, int(sc.depth), rng, render.noise_sigma(sc))


def sample_frame(rng: np.random.Generator, width: int = DEFAULT_WIDTH,
                 height: int = DEFAULT_HEIGHT, band_px: float = DEFAULT_BAND,
                 degree: int = 16, poly: int = 0x1002D, pitch_mm: float = 1.0,
                 angle_deg: Optional[float] = None, lateral_px: Optional[float] = None,
                 spots: Optional[int] = None, scratches: Optional[int] = None,
                 background: Optional[float] = None, **overrides) -> FrameScene:
    """A frame drawn over the envelope: the tape and optics by
    render.sample_scene (n = width, rows = 1; ``overrides`` as there), the
    rest by frame_around."""
    overrides = dict(overrides)
    overrides["n"] = int(width)
    overrides["rows"] = 1
    sc = render.sample_scene(rng, degree=degree, poly=poly, pitch_mm=pitch_mm, **overrides)
    return frame_around(sc, rng, width, height, band_px, angle_deg, lateral_px, spots,
                        scratches, background)


def frame_around(sc: Scene, rng: np.random.Generator, width: int = DEFAULT_WIDTH,
                 height: int = DEFAULT_HEIGHT, band_px: float = DEFAULT_BAND,
                 angle_deg: Optional[float] = None, lateral_px: Optional[float] = None,
                 spots: Optional[int] = None, scratches: Optional[int] = None,
                 background: Optional[float] = None) -> FrameScene:
    """A frame of the 1-D scene sc; what is None is drawn: the angle within
    +-3 degrees, the lateral offset within the part of the height that keeps
    the band in the frame at the reference point, the background 0.1..0.6,
    0 or 1 dirt spot (30 %) and 0 or 1 scratch (30 %); counts of spots and
    scratches when given."""
    ang = float(rng.uniform(-3.0, 3.0)) if angle_deg is None else float(angle_deg)
    lim = max(0.0, (height - band_px) / 2.0 - 2.0)
    lat = float(rng.uniform(-lim, lim)) if lateral_px is None else float(lateral_px)
    bg = float(rng.uniform(0.1, 0.6)) if background is None else float(background)
    nsp = (1 if rng.random() < 0.3 else 0) if spots is None else int(spots)
    view = width / sc.ppb
    sp = []
    for _ in range(nsp):
        wb = float(rng.uniform(0.5, 3.0))
        hp = float(rng.uniform(0.3, 1.0)) * band_px
        a = float(rng.uniform(-0.5, 0.5)) * (band_px - hp)
        c = float(rng.uniform(-view / 2.0, view / 2.0))
        v = float(rng.uniform(0.0, 0.3)) if rng.random() < 0.5 else float(rng.uniform(0.9, 1.1))
        sp.append((c, a, wb, hp, v))
    nsc = (1 if rng.random() < 0.3 else 0) if scratches is None else int(scratches)
    scr = []
    for _ in range(nsc):
        length = float(rng.uniform(0.05, 0.5)) * width
        x0 = float(rng.uniform(0.0, width - length))
        y0 = float(rng.uniform(0.0, height))
        ang2 = math.radians(float(rng.uniform(-60.0, 60.0)))
        x1 = x0 + length * math.cos(ang2)
        y1 = y0 + length * math.sin(ang2)
        wpx = float(rng.uniform(0.3, 1.2))
        v = float(rng.uniform(0.2, 0.6)) if rng.random() < 0.5 else float(rng.uniform(1.0, 1.3))
        scr.append((x0, y0, x1, y1, wpx, v))
    sc = dataclasses.replace(sc, n=int(width), rows=1)
    return FrameScene(scene=sc, width=int(width), height=int(height), band_px=float(band_px),
                      lateral_px=lat, angle_deg=ang, background=bg, spots=tuple(sp),
                      scratches=tuple(scr))


# --------------------------------------------------------------------------
# Files


def write_frame(path: Union[str, Path], frame: np.ndarray) -> Path:
    """Write a frame as binary PGM (.pgm) or PNG (.png) with cv2.imwrite."""
    import cv2
    path = Path(path)
    ext = path.suffix.lower()
    if frame.dtype not in (np.uint8, np.uint16) or frame.ndim != 2:
        raise ValueError("a frame is a 2-D uint8 or uint16 array")
    if ext == ".pgm":
        params = [cv2.IMWRITE_PXM_BINARY, 1]
    elif ext == ".png":
        params = []
    else:
        raise ValueError(f"frames are written as .pgm or .png (got {path.name!r})")
    if not cv2.imwrite(str(path), frame, params):
        raise OSError(f"cannot write {path}")
    return path


def _read_pgm(path: Path) -> Tuple[np.ndarray, int]:
    data = path.read_bytes()
    tokens: List[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            while pos < len(data) and data[pos:pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace() and data[pos:pos + 1] != b"#":
            pos += 1
        if start == pos:
            raise ValueError(f"{path}: truncated PGM header")
        tokens.append(data[start:pos])
    if tokens[0] != b"P5":
        raise ValueError(f"{path}: not a binary PGM (P5)")
    w, h, maxval = (int(t) for t in tokens[1:])
    pos += 1                                  # the single whitespace after maxval
    dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
    need = w * h * dtype.itemsize
    if len(data) - pos < need:
        raise ValueError(f"{path}: PGM data truncated")
    a = np.frombuffer(data, dtype=dtype, count=w * h, offset=pos).reshape(h, w)
    return a.astype(np.uint16 if maxval > 255 else np.uint8), maxval


def read_frame(path: Union[str, Path]) -> Tuple[np.ndarray, int]:
    """(frame, maxval) of a PGM (parsed here) or any image cv2 reads (colour
    converted to grey)."""
    path = Path(path)
    if path.suffix.lower() == ".pgm":
        return _read_pgm(path)
    import cv2
    a = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise ValueError(f"{path}: cannot read image")
    if a.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if a.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        a = cv2.cvtColor(a, code)
    if a.dtype == np.uint8:
        return a, 255
    if a.dtype == np.uint16:
        return a, 65535
    a = np.clip(a.astype(np.float64), 0, None)
    top = float(a.max()) or 1.0
    return np.rint(a * 65535.0 / top).astype(np.uint16), 65535


def write_truth(path: Union[str, Path], truth: dict) -> Path:
    path = Path(path)
    with open(path, "w") as f:
        json.dump(truth, f, indent=1)
        f.write("\n")
    return path


# --------------------------------------------------------------------------
# Host-side band sum (not the firmware's frame stage)


def band_rows(frame: np.ndarray) -> Tuple[int, int]:
    """[lo, hi) of the rows where the tape is: the bars make the rows of the
    band vary strongly along x, so each row's standard deviation over the
    middle third of the columns (rows smoothed over 3) is its score; the run
    of rows around the best one scoring at least half of it, less two rows at
    each end (the band's blurred edges)."""
    a = np.asarray(frame, dtype=np.float64)
    h, w = a.shape
    c0, c1 = w // 3, max(w // 3 + 2, (2 * w) // 3)
    mid = a[:, c0:c1]
    if h >= 3:
        pad = np.pad(mid, ((1, 1), (0, 0)), mode="edge")
        mid = (pad[:-2] + pad[1:-1] + pad[2:]) / 3.0
    act = mid.std(axis=1)
    k = int(np.argmax(act))
    thr = 0.5 * act[k]
    lo = k
    while lo > 0 and act[lo - 1] >= thr:
        lo -= 1
    hi = k + 1
    while hi < h and act[hi] >= thr:
        hi += 1
    if hi - lo > 6:
        lo, hi = lo + 2, hi - 2
    return lo, hi


def profile_from_frame(frame: np.ndarray, rows=None, maxval: Optional[int] = None) -> np.ndarray:
    """A line profile (uint16, one sample per column) from a frame: the sum
    of ``rows`` (None: band_rows(frame); a (lo, hi) pair, a slice or a
    sequence of row indices), scaled down when the sum could pass 65535.

    A simple host-side band sum: it is not the firmware's frame stage
    (``plim.native.Detector.run_frame``), and it reads the tape along image
    rows, so a rotated band off the centre row reads lateral_px * tan(angle)
    pixels from the truth."""
    a = np.asarray(frame)
    if a.ndim != 2:
        raise ValueError("a frame is a 2-D array")
    if rows is None:
        rows = band_rows(a)
    if isinstance(rows, slice):
        sel = a[rows]
    elif isinstance(rows, tuple) and len(rows) == 2 and all(isinstance(r, (int, np.integer)) for r in rows):
        sel = a[int(rows[0]):int(rows[1])]
    else:
        sel = a[np.asarray(list(rows), dtype=np.intp)]
    if sel.shape[0] == 0:
        raise ValueError("no rows selected")
    if maxval is None:
        maxval = 255 if a.dtype == np.uint8 else 65535
    total = sel.astype(np.int64).sum(axis=0)
    top = sel.shape[0] * int(maxval)
    if top > 65535:
        total = np.rint(total * (65535.0 / top))
    return np.clip(total, 0, 65535).astype(np.uint16)


# --------------------------------------------------------------------------
# Trajectories (demos)


@dataclass
class TrajectoryPoint:
    index: int
    t_s: float              # time of the frame (middle of the exposure)
    position_mm: float      # true position at t_s
    velocity_mm_s: float
    accel_mm_s2: float


TRAJECTORY_KINDS = ("trapezoid", "constant", "sine")


def _trapezoid(t, dist, v, a):
    """Position, velocity, acceleration at time t of a rest-to-rest move of
    dist >= 0 with speed limit v and acceleration limit a; and the duration."""
    ta = v / a
    if a * ta * ta >= dist:             # triangle: v_max not reached
        ta = math.sqrt(dist / a)
        vp = a * ta
        tc = 0.0
    else:
        vp = v
        tc = (dist - a * ta * ta) / v
    total = 2 * ta + tc
    if t <= 0:
        return 0.0, 0.0, 0.0, total
    if t < ta:
        return 0.5 * a * t * t, a * t, a, total
    if t < ta + tc:
        return 0.5 * a * ta * ta + vp * (t - ta), vp, 0.0, total
    if t < total:
        r = total - t
        return dist - 0.5 * a * r * r, a * r, -a, total
    return dist, 0.0, 0.0, total


def trajectory(kind: str = "trapezoid", length_mm: float = 100.0, v_max_mm_s: float = 50.0,
               accel: float = 200.0, fps: float = 30.0, start_mm: float = 1000.0,
               dwell_s: float = 0.0) -> List[TrajectoryPoint]:
    """True positions of an axis sampled at fps, from start_mm over length_mm
    (negative: towards smaller positions).

    kind "trapezoid": rest to rest, acceleration limit ``accel`` (mm/s^2)
    and speed limit v_max_mm_s (a triangle when the move is too short);
    "constant": v_max_mm_s throughout (already moving at the first frame);
    "sine": start + length (1 - cos(2 pi t / T)) / 2 over one period T = pi
    length / v_max (out and back, peak speed v_max). dwell_s of standstill is
    added before and after. Frame k is at t = k / fps, k = 0 .. ceil(total
    fps) (the last one at or just after the end, at rest), the instant being the
    middle of the exposure."""
    if kind not in TRAJECTORY_KINDS:
        raise ValueError(f"kind must be one of {', '.join(TRAJECTORY_KINDS)} (got {kind!r})")
    if not v_max_mm_s > 0:
        raise ValueError(f"v_max_mm_s must be > 0 (got {v_max_mm_s})")
    if not accel > 0:
        raise ValueError(f"accel must be > 0 (got {accel})")
    if not fps > 0:
        raise ValueError(f"fps must be > 0 (got {fps})")
    if not dwell_s >= 0:
        raise ValueError(f"dwell_s must be >= 0 (got {dwell_s})")
    sgn = -1.0 if length_mm < 0 else 1.0
    dist = abs(float(length_mm))
    if kind == "trapezoid":
        move = _trapezoid(0.0, dist, v_max_mm_s, accel)[3]
    elif kind == "constant":
        move = dist / v_max_mm_s
    else:
        move = math.pi * dist / v_max_mm_s if dist > 0 else 0.0
    total = move + 2 * dwell_s
    count = int(math.ceil(total * fps - 1e-9)) + 1      # the last frame at rest at the end
    pts = []
    for k in range(count):
        t = k / fps
        tm = min(max(t - dwell_s, 0.0), move)
        moving = 0.0 < t - dwell_s < move
        if kind == "trapezoid":
            p, v, a, _ = _trapezoid(tm, dist, v_max_mm_s, accel)
        elif kind == "constant":
            inside = -1e-9 <= t - dwell_s <= move + 1e-9
            p, v, a = v_max_mm_s * tm, (v_max_mm_s if inside else 0.0), 0.0
        else:
            w = 2 * math.pi / move if move > 0 else 0.0
            p = 0.5 * dist * (1 - math.cos(w * tm))
            v = 0.5 * dist * w * math.sin(w * tm) if moving else 0.0
            a = 0.5 * dist * w * w * math.cos(w * tm) if moving else 0.0
        pts.append(TrajectoryPoint(k, t, start_mm + sgn * p, sgn * v, sgn * a))
    return pts


def motion_bits(velocity_mm_s: float, exposure_s: float, pitch_mm: float = 1.0) -> float:
    """Motion blur (box length, bits) of a frame exposed for exposure_s."""
    return abs(float(velocity_mm_s)) * float(exposure_s) / float(pitch_mm)
