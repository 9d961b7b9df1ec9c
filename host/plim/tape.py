"""Printable PLIM position tapes (docs/conventions.md sections 1, 2 and 7).

Two halves, kept apart:

* the *model*: :func:`plan` checks a request and lays it out as plain data in
  millimetres (:class:`TapeLayout` -> :class:`Page` -> :class:`Segment`, each
  holding :class:`Rect` and :class:`Text` items). Nothing in it knows about a
  file format;
* the *writers*: :func:`write_pdf` (reportlab), :func:`write_svg` (drawsvg),
  :func:`write_png` (numpy + OpenCV, exact pixel grid) and
  :func:`write_manifest`; :func:`write` does an output and its manifest
  together. Every writer writes to a temporary file in the target directory
  and renames it into place (``os.replace``) only when everything succeeded;
  on any error the temporary files are removed, so a partial file is never
  left behind. The manifest lists the outputs it describes; an existing
  FILE.json of the same tape keeps its other formats' outputs, one of
  another tape is never replaced unless asked (:func:`merged_outputs`).
  plim.manifest reads manifests back.

Geometry (the *tape frame*, every page): x runs along the tape, y runs down
the page, origin at the page's top left corner, millimetres. Bit k of a
segment that starts at bit S occupies x in [x0 + (k-S) p, x0 + (k-S+1) p),
y in the segment's bar band [band_y0, band_y1); '1' bits are black, '0' bits
white (docs/conventions.md section 2). Sheets (A4, Letter) are used in landscape, the tape
along the long side. A roll (``roll:WIDTHxLENGTH``) is a page WIDTH wide and
LENGTH long with the tape running along its length: its physical page is
WIDTH x LENGTH and the writers turn the tape frame 90 degrees clockwise onto
it (tape-frame (x, y) -> physical (H - y, x), H the tape frame's height, so
the tape's start is at the leading edge of the roll).

A strip (one segment) from top to bottom: the info line (family, ID,
polynomial, pitch, bit range), a clearance, the bar band (``height_mm``, the
only thing the sensor reads), a clearance, tick marks and the absolute
position labels (mm). Nothing but bars is ever inside the band, and the bars
are bordered by white quiet zones (``quiet_mm``) at the tape's two ends.

Long tapes are split into segments, stacked as rows on a page and continued
on further pages. The own ranges of consecutive segments are adjacent
([a_i, a_i+1), [a_i+1, ...)); every segment but the last also prints
``overlap`` bits past its own end (the same bits the next segment starts
with). Joining: cut segment i+1 at its start mark (its first bit's left edge)
and lay it over segment i's overlap so that the cut edge is on segment i's
join mark and the bars run on; the overlap beneath hides any gap. Each page
carries a 100 mm scale bar to check that it was printed at 100 %.

A repair patch (``repair=(FROM_MM, TO_MM)``) is a tape of the exact absolute
bits over [FROM - overlap, TO + overlap] (whole bits), without quiet zones,
with marks at FROM and TO, to be laid on the damaged tape with its bars and
labels matching.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import re
import tempfile
import zlib
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence as Seq, Tuple

import numpy as np

from . import sequence as sq
from .errors import PlimError, UsageError


class TapeError(UsageError):
    """A request that cannot be printed: reported on one line, exit status 2."""


class TapeWriteError(PlimError):
    """An output that could not be written (exit status 1); nothing is left
    half-written."""


class ManifestConflictError(PlimError):
    """FILE.json exists and describes another tape (exit status 1)."""


# ------------------------------------------------------------------ constants

FORMATS = ("pdf", "svg", "png")
SHEETS: Dict[str, Tuple[float, float]] = {   # name -> (long side, short side), mm
    "A4": (297.0, 210.0),
    "LETTER": (279.4, 215.9),
}
SHEET_NAMES = {"A4": "A4", "LETTER": "Letter"}
MARGIN_SHEET_MM = 10.0    # printers cannot print to the sheet's edge
MARGIN_ROLL_MM = 3.0
MARGIN_TAPE_MM = 5.0      # the page sized to a single strip (no --page)
PDF_MAX_MM = 5080.0       # 200 inches: the largest page PDF readers accept
PNG_MAX_PIXELS = 1 << 28  # per page
MANIFEST_MAX = 48 * 1024  # bytes; plim-detect --tape reads at most 64 KiB
MIN_PX_PER_BIT = 2.0      # PNG: at least two pixels per bit

INFO_SIZE = 2.5           # font sizes (em), mm
LABEL_SIZE = 2.2
FOOT_SIZE = 2.5
ASCENT = 0.75             # text extent above the baseline, em (Helvetica caps: 0.72)
DESCENT = 0.25            # below the baseline (Helvetica: 0.21)
CHAR_W = 0.6              # a character's width, em (Helvetica digits: 0.556)
MIN_TEXT_SIZE = 1.8       # the info line and caption shrink to this at most, mm

CLEAR_MM = 1.5            # white between the bar band and anything else
INFO_BASE = 2.4           # info line baseline, from the strip's top
BAND_TOP = INFO_BASE + DESCENT * INFO_SIZE + CLEAR_MM   # 4.525
TICK_MAJOR = 2.5
TICK_MINOR = 1.2
TICK_HALF = 1.8          # halfway between labels
TICK_W = 0.15
MARK_W = 0.25
ROW_GAP = 4.0             # between stacked strips (cut here)
FOOTER_H = 5.0            # scale bar and page caption
SCALE_MM = 100.0
SCALE_END_W = 0.2
INFO_INDENT = 1.5         # info text starts this far right of the first bit


def _strip_tail() -> float:
    """Strip height below the bar band: clearance, ticks, labels."""
    return CLEAR_MM + TICK_MAJOR + 0.4 + (ASCENT + DESCENT) * LABEL_SIZE + 0.2


# ------------------------------------------------------------------ the model


@dataclass(frozen=True)
class Rect:
    """A filled black rectangle, tape frame, mm. kind: bar, tick, mark, scale."""
    x: float
    y: float
    w: float
    h: float
    kind: str


@dataclass(frozen=True)
class Text:
    """A line of text, tape frame, mm: (x, y) is the anchor on the baseline,
    size the font size (em); anchor 'start', 'middle' or 'end'.
    kind: info, label, caption."""
    x: float
    y: float
    size: float
    text: str
    anchor: str
    kind: str

    def bbox(self) -> Tuple[float, float, float, float]:
        """A generous estimate (x0, y0, x1, y1) of the ink."""
        w = CHAR_W * self.size * len(self.text)
        x0 = {"start": self.x, "middle": self.x - w / 2, "end": self.x - w}[self.anchor]
        return (x0, self.y - ASCENT * self.size, x0 + w, self.y + DESCENT * self.size)


@dataclass
class Segment:
    """One strip: bits [start_bit, end_bit) printed; [start_bit, own_end_bit)
    its own range, the rest the overlap with the next segment."""
    index: int            # 1-based over the whole tape
    page: int             # 1-based
    row: int              # 1-based on its page
    start_bit: int
    end_bit: int          # exclusive, printed
    own_end_bit: int      # exclusive; = the next segment's start_bit
    x0: float             # left edge of bit start_bit
    y0: float             # strip top
    band_y0: float
    band_y1: float
    y1: float             # strip bottom
    quiet_before: float
    quiet_after: float
    rects: List[Rect] = field(default_factory=list)
    texts: List[Text] = field(default_factory=list)
    info_variants: List[str] = field(default_factory=list)  # the info line, shorter ones

    @property
    def bits(self) -> int:
        return self.end_bit - self.start_bit

    @property
    def overlap_bits(self) -> int:
        return self.end_bit - self.own_end_bit

    def bit_x(self, k: int, pitch: float) -> float:
        return self.x0 + (k - self.start_bit) * pitch


@dataclass
class Page:
    number: int           # 1-based
    width: float          # tape frame, mm (along the tape)
    height: float
    rotated: bool         # physical page = height x width, tape frame turned 90 degrees
    segments: List[Segment] = field(default_factory=list)
    rects: List[Rect] = field(default_factory=list)    # page furniture (scale bar)
    texts: List[Text] = field(default_factory=list)

    @property
    def physical_size(self) -> Tuple[float, float]:
        """(width, height) of the sheet as printed, mm."""
        return (self.height, self.width) if self.rotated else (self.width, self.height)


@dataclass(frozen=True)
class PageSpec:
    name: str             # "A4", "Letter", "roll:WxL" or "tape"
    width: float          # tape frame (along the tape); 0 for "tape" (sized to fit)
    height: float
    rotated: bool
    margin: float


@dataclass
class TapeLayout:
    degree: int
    ident: int
    poly: int
    period: int
    pitch: float
    start_bit: int
    end_bit: int          # exclusive
    bits: np.ndarray      # s[start_bit .. end_bit-1], uint8
    kind: str             # "tape" or "repair"
    height: float
    quiet: float
    label_every: float
    tick_every: float
    overlap: float
    overlap_bits: int
    min_feature: float
    page_spec: PageSpec
    pages: List[Page]
    repair: Optional[Tuple[float, float]] = None

    @property
    def count(self) -> int:
        return self.end_bit - self.start_bit

    @property
    def segments(self) -> List[Segment]:
        return [s for p in self.pages for s in p.segments]

    def bits_of(self, seg: Segment) -> np.ndarray:
        return self.bits[seg.start_bit - self.start_bit:seg.end_bit - self.start_bit]


# ------------------------------------------------------------------ requests


def _fmt(v: float) -> str:
    """A length in mm, at most 3 decimals, no trailing zeros."""
    s = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _finite(name: str, v: float) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise TapeError(f"{name} must be a number (got {v!r})") from None
    if not math.isfinite(v):
        raise TapeError(f"{name} must be a finite number (got {v})")
    return v


def parse_page(text: Optional[str]) -> PageSpec:
    """'A4', 'Letter', 'roll:WIDTHxLENGTH' (mm) or None (one strip, page
    sized to the tape)."""
    if text is None or text == "" or text.lower() == "tape":
        return PageSpec("tape", 0.0, 0.0, False, MARGIN_TAPE_MM)
    key = text.strip().upper()
    if key in SHEETS:
        long_side, short_side = SHEETS[key]
        return PageSpec(SHEET_NAMES[key], long_side, short_side, False, MARGIN_SHEET_MM)
    m = re.fullmatch(r"ROLL:\s*([0-9]*\.?[0-9]+)\s*[X*]\s*([0-9]*\.?[0-9]+)", key)
    if m:
        width, length = float(m.group(1)), float(m.group(2))
        if not (width > 0 and length > 0):
            raise TapeError(f"--page {text}: width and length must be greater than 0")
        return PageSpec(f"roll:{_fmt(width)}x{_fmt(length)}", length, width, True, MARGIN_ROLL_MM)
    raise TapeError(f"--page must be A4, Letter or roll:WIDTHxLENGTH in mm (got {text!r})")


def output_format(path: str) -> str:
    """'pdf', 'svg' or 'png' from the file name (TapeError otherwise)."""
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in FORMATS:
        raise TapeError(
            f"unknown output format {('.' + ext) if ext else '(no extension)'} for {path!r}: "
            "use FILE.svg, FILE.pdf or FILE.png")
    return ext


def manifest_path(path: str) -> str:
    """FILE.json beside FILE.svg|pdf|png."""
    return os.path.splitext(path)[0] + ".json"


def page_paths(path: str, pages: int, fmt: Optional[str] = None) -> List[str]:
    """The files of an output: one PDF; one SVG/PNG per page, FILE-1.svg, ...
    when there is more than one page."""
    fmt = fmt or output_format(path)
    if fmt == "pdf" or pages == 1:
        return [path]
    root, ext = os.path.splitext(path)
    w = len(str(pages))
    return [f"{root}-{i:0{w}d}{ext}" for i in range(1, pages + 1)]


def plan(degree: int = sq.DEFAULT_DEGREE, ident: int = sq.DEFAULT_ID,
         pitch_mm: float = 1.0, start: Optional[int] = None,
         bits: Optional[int] = None, length_mm: Optional[float] = None,
         height_mm: float = 10.0, label_every_mm: float = 10.0,
         tick_every_mm: float = 1.0, quiet_mm: float = 5.0,
         page: Optional[str] = None, overlap_mm: float = 5.0,
         repair: Optional[Tuple[float, float]] = None,
         min_feature_mm: float = 0.2, margin_mm: Optional[float] = None,
         fmt: Optional[str] = None, dpi: float = 600.0) -> TapeLayout:
    """Check a request and lay it out. Raises TapeError (or SequenceError for
    a family or ID outside the tables) before anything is written.

    Without ``bits`` and ``length_mm`` the tape runs to the end of the
    sequence. ``length_mm`` is rounded up to whole bits. ``fmt`` and ``dpi``
    only add the checks of that output format (page size, pixels per bit).
    """
    degree = sq.check_degree(degree)
    poly = sq.poly_for_id(degree, ident)
    period = (1 << degree) - 1

    pitch = _finite("--pitch-mm", pitch_mm)
    min_feature = _finite("--min-feature-mm", min_feature_mm)
    if not min_feature > 0:
        raise TapeError(f"--min-feature-mm must be greater than 0 (got {_fmt(min_feature)})")
    if not pitch > 0:
        raise TapeError(f"--pitch-mm must be greater than 0 (got {pitch:g})")
    if abs(pitch * 1000 - round(pitch * 1000)) > 1e-6 * max(1.0, pitch * 1000):
        raise TapeError(
            f"--pitch-mm {pitch:g} is not a whole number of um ({pitch * 1000:g} um): the "
            "sensor's pitch register and plim-detect take the pitch in whole um")
    if pitch < min_feature * (1 - 1e-9):
        raise TapeError(
            f"--pitch-mm {pitch:g} is finer than the printer can place "
            f"(--min-feature-mm {min_feature:g})")
    height = _finite("--height-mm", height_mm)
    if not height > 0:
        raise TapeError(f"--height-mm must be greater than 0 (got {height:g})")
    if height < min_feature:
        raise TapeError(f"--height-mm {height:g} is below --min-feature-mm {min_feature:g}")
    quiet = _finite("--quiet-mm", quiet_mm)
    if quiet < 0:
        raise TapeError(f"--quiet-mm must be 0 or more (got {quiet:g})")
    overlap = _finite("--overlap-mm", overlap_mm)
    if overlap < 0:
        raise TapeError(f"--overlap-mm must be 0 or more (got {overlap:g})")
    label_every = _finite("--label-every-mm", label_every_mm)
    tick_every = _finite("--tick-every-mm", tick_every_mm)
    if label_every < 0:
        raise TapeError(f"--label-every-mm must be 0 (no labels) or more (got {label_every:g})")
    if tick_every < 0:
        raise TapeError(f"--tick-every-mm must be 0 (no ticks) or more (got {tick_every:g})")
    if 0 < tick_every < 2 * TICK_W:
        raise TapeError(f"--tick-every-mm must be at least {_fmt(2 * TICK_W)} (got {tick_every:g})")
    if fmt is not None and fmt not in FORMATS:
        raise TapeError(f"unknown output format {fmt!r}: use svg, pdf or png")

    # -- which bits
    if repair is not None:
        if start is not None or bits is not None or length_mm is not None:
            raise TapeError("--repair gives the bit range itself: drop --start, --bits and --length-mm")
        lo, hi = (_finite("--repair FROM_MM", repair[0]), _finite("--repair TO_MM", repair[1]))
        end_mm = period * pitch
        if not 0 <= lo < hi <= end_mm * (1 + 1e-12):
            raise TapeError(
                f"--repair FROM_MM TO_MM must satisfy 0 <= FROM < TO <= {_fmt(end_mm)} "
                f"(the end of the sequence at this pitch; got {_fmt(lo)} {_fmt(hi)})")
        k0 = max(0, math.floor((lo - overlap) / pitch + 1e-9))
        k1 = min(period, math.ceil((hi + overlap) / pitch - 1e-9))
        start_bit, end_bit, kind = k0, max(k1, k0 + 1), "repair"
        repair = (lo, hi)
        quiet_ends = 0.0
    else:
        start_bit = 0 if start is None else start
        if not isinstance(start_bit, (int, np.integer)) or not 0 <= start_bit < period:
            raise TapeError(
                f"--start must be in 0..{period - 1} for degree {degree} (got {start_bit})")
        if bits is not None and length_mm is not None:
            raise TapeError("give --bits or --length-mm, not both")
        if bits is not None:
            if not isinstance(bits, (int, np.integer)) or bits < 1:
                raise TapeError(f"--bits must be 1 or more (got {bits})")
            count = int(bits)
        elif length_mm is not None:
            length = _finite("--length-mm", length_mm)
            if not length > 0:
                raise TapeError(f"--length-mm must be greater than 0 (got {length:g})")
            count = max(1, math.ceil(length / pitch - 1e-9))
        else:
            count = period - start_bit
        if start_bit + count > period:
            raise TapeError(
                f"bits {start_bit}..{start_bit + count - 1} run past the end of the sequence "
                f"(degree {degree} has bits 0..{period - 1}; at most {period - start_bit} "
                f"bits from {start_bit})")
        start_bit, end_bit, kind = int(start_bit), int(start_bit + count), "tape"
        quiet_ends = quiet

    # -- labels must fit between each other
    if label_every > 0:
        widest = max(len(_fmt(start_bit * pitch)), len(_fmt(end_bit * pitch)),
                     len(_fmt(label_every)))
        need = CHAR_W * LABEL_SIZE * widest + 1.0
        if label_every < need:
            raise TapeError(
                f"--label-every-mm {label_every:g} is too small for labels like "
                f"'{_fmt(end_bit * pitch)}' (at least {_fmt(math.ceil(need * 10) / 10)} mm, "
                "or 0 for none)")

    spec = parse_page(page)
    if margin_mm is not None:
        margin = _finite("--margin-mm", margin_mm)
        if margin < 0:
            raise TapeError(f"--margin-mm must be 0 or more (got {margin:g})")
        spec = PageSpec(spec.name, spec.width, spec.height, spec.rotated, margin)
    ov_bits = math.ceil(overlap / pitch - 1e-9) if overlap > 0 else 0

    strip_h = BAND_TOP + height + _strip_tail()
    layout = TapeLayout(
        degree=degree, ident=int(ident), poly=poly, period=period, pitch=pitch,
        start_bit=start_bit, end_bit=end_bit,
        bits=sq.Sequence(degree, poly=poly, ident=ident).window(start_bit, end_bit - start_bit),
        kind=kind, height=height, quiet=quiet_ends, label_every=label_every,
        tick_every=tick_every, overlap=overlap, overlap_bits=ov_bits,
        min_feature=min_feature, page_spec=spec, pages=[], repair=repair)
    _paginate(layout, strip_h)
    _check_format(layout, fmt, dpi)
    return layout


def _paginate(t: TapeLayout, strip_h: float) -> None:
    spec, p, m = t.page_spec, t.pitch, t.page_spec.margin
    what = f"--page {spec.name}"
    if spec.name == "tape":
        length = max(t.count * p + 2 * t.quiet, SCALE_MM + SCALE_END_W)
        width = 2 * m + length
        height = 2 * m + strip_h + ROW_GAP + FOOTER_H
        pages = [Page(1, width, height, False)]
        bounds = [(t.start_bit, t.end_bit, t.end_bit)]
        rows_per_page = 1
    else:
        across = "wide" if spec.rotated else "high"
        need_h = 2 * m + strip_h + ROW_GAP + FOOTER_H
        if spec.height + 1e-9 < need_h:
            raise TapeError(
                f"{what} is {_fmt(spec.height)} mm {across}: a tape {_fmt(t.height)} mm high "
                f"needs {_fmt(math.ceil(need_h * 10) / 10)} mm (strip, margins and scale bar)")
        usable = spec.width - 2 * m
        if usable + 1e-9 < SCALE_MM + SCALE_END_W:
            raise TapeError(
                f"{what} is {_fmt(spec.width)} mm long: at least "
                f"{_fmt(2 * m + SCALE_MM + 1)} mm are needed (the 100 mm scale bar)")
        rows_per_page = int((spec.height - 2 * m - FOOTER_H + 1e-9) // (strip_h + ROW_GAP))
        bounds = []
        a = t.start_bit
        while a < t.end_bit:
            lead = t.quiet if a == t.start_bit else 0.0
            cap = math.floor((usable - lead) / p + 1e-9)
            rest = t.end_bit - a
            if rest * p + lead + t.quiet <= usable + 1e-9:
                bounds.append((a, t.end_bit, t.end_bit))
                break
            own = min(cap - t.overlap_bits, rest - 1)
            if own < 1:
                raise TapeError(
                    f"{what} is {_fmt(spec.width)} mm long: too short for a segment with "
                    f"{_fmt(t.quiet)} mm quiet zone and {t.overlap_bits} bits of overlap "
                    f"(reduce --quiet-mm or --overlap-mm)")
            bounds.append((a, min(a + own + t.overlap_bits, t.end_bit), a + own))
            a += own
        n_pages = -(-len(bounds) // rows_per_page)
        pages = [Page(i + 1, spec.width, spec.height, spec.rotated) for i in range(n_pages)]
    n = len(bounds)
    for j, (a, b, own_end) in enumerate(bounds):
        pg = pages[j // rows_per_page]
        row = j % rows_per_page
        y0 = m + row * (strip_h + ROW_GAP)
        qb = t.quiet if j == 0 else 0.0
        qa = t.quiet if j == n - 1 else 0.0
        seg = Segment(index=j + 1, page=pg.number, row=row + 1, start_bit=a, end_bit=b,
                      own_end_bit=own_end, x0=m + qb, y0=y0, band_y0=y0 + BAND_TOP,
                      band_y1=y0 + BAND_TOP + t.height, y1=y0 + strip_h,
                      quiet_before=qb, quiet_after=qa)
        _draw_segment(t, seg, n)
        pg.segments.append(seg)
    for pg in pages:
        _draw_footer(t, pg, len(pages))
        _fit_texts(t, pg)
    t.pages = pages


def _fit_texts(t: TapeLayout, pg: Page) -> None:
    """Every text inside the page: a page sized to the tape grows to hold its
    info line (a margin from its edge); on a sheet or roll the info line and
    the caption take a shorter form and shrink to fit (down to MIN_TEXT_SIZE),
    and a position label at the page's end that would run off it is left out
    (its tick stays). TapeError when a text still cannot fit."""
    m = t.page_spec.margin
    texts = [tx for seg in pg.segments for tx in seg.texts] + pg.texts
    if t.page_spec.name == "tape":
        right = max(tx.bbox()[2] for tx in texts)
        pg.width = max(pg.width, math.ceil((right + m) * 10) / 10)
    limit = pg.width - m
    for seg in pg.segments:   # a label at a page's end that would run off it is left out
        seg.texts = [tx for tx in seg.texts if tx.kind != "label"
                     or (tx.bbox()[0] >= 0 and tx.bbox()[2] <= pg.width)]
    for holder in pg.segments + [pg]:
        for i, tx in enumerate(holder.texts):
            if tx.bbox()[2] <= limit + 1e-9 or tx.kind not in ("info", "caption"):
                continue
            forms = getattr(holder, "info_variants", None) if tx.kind == "info" else None
            for text in forms or [tx.text]:   # the first that fits, shrunk if need be
                size = min(tx.size, (limit - tx.x) / (CHAR_W * len(text)))
                if size >= MIN_TEXT_SIZE:
                    break
            else:
                need = tx.x + CHAR_W * MIN_TEXT_SIZE * len(text) + m
                raise TapeError(
                    f"--page {t.page_spec.name}: the {tx.kind} line needs a page at least "
                    f"{_fmt(math.ceil(need))} mm long: use a longer page or a sheet")
            holder.texts[i] = Text(tx.x, tx.y, size, text, tx.anchor, tx.kind)
    for tx in [tx for seg in pg.segments for tx in seg.texts] + pg.texts:
        x0, y0, x1, y1 = tx.bbox()
        if x0 < -1e-9 or y0 < -1e-9 or x1 > pg.width + 1e-9 or y1 > pg.height + 1e-9:
            raise TapeError(
                f"the {tx.kind} '{tx.text}' would run off the page "
                f"({_fmt(pg.width)} x {_fmt(pg.height)} mm): raise --margin-mm")


def _draw_segment(t: TapeLayout, seg: Segment, n_segments: int) -> None:
    p = t.pitch
    bits = t.bits_of(seg)
    # bars: one rectangle per run of '1' bits
    padded = np.concatenate(([0], bits.astype(np.int8), [0]))
    d = np.diff(padded)
    for i, j in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        seg.rects.append(Rect(seg.x0 + int(i) * p, seg.band_y0, int(j - i) * p,
                              t.height, "bar"))
    lo_mm, hi_mm = seg.start_bit * p, seg.end_bit * p
    tick_top = seg.band_y1 + CLEAR_MM

    def multiples(step: float) -> List[float]:
        if step <= 0:
            return []
        m0 = math.ceil(lo_mm / step - 1e-9)
        m1 = math.floor(hi_mm / step + 1e-9)
        return [m * step for m in range(m0, m1 + 1)]

    def is_label(c: float) -> bool:
        if t.label_every <= 0:
            return False
        q = c / t.label_every
        return abs(q - round(q)) < 1e-6

    ticks = set()
    for c in multiples(t.tick_every) + multiples(t.label_every):
        key = round(c, 6)
        if key in ticks:
            continue
        ticks.add(key)
        x = seg.x0 + (c - lo_mm)
        major = is_label(c)
        half = t.label_every > 0 and is_label(c + t.label_every / 2)
        length = TICK_MAJOR if major else TICK_HALF if half else TICK_MINOR
        seg.rects.append(Rect(x - TICK_W / 2, tick_top, TICK_W, length, "tick"))
        if major:
            seg.texts.append(Text(x, tick_top + TICK_MAJOR + 0.4 + ASCENT * LABEL_SIZE,
                                  LABEL_SIZE, _fmt(c), "middle", "label"))
    # alignment marks, above and below the band, never in it
    marks = []
    if seg.index > 1:
        marks.append(seg.x0)
    if seg.index < n_segments:
        marks.append(seg.bit_x(seg.own_end_bit, p))
    if t.repair is not None:
        for c in t.repair:
            if lo_mm - 1e-9 <= c <= hi_mm + 1e-9:
                marks.append(seg.x0 + (c - lo_mm))
    for x in marks:
        seg.rects.append(Rect(x - MARK_W / 2, seg.y0, MARK_W,
                              seg.band_y0 - CLEAR_MM - seg.y0, "mark"))
        seg.rects.append(Rect(x - MARK_W / 2, seg.band_y1 + CLEAR_MM, MARK_W,
                              seg.y1 - seg.band_y1 - CLEAR_MM, "mark"))
    # the info line, and shorter forms of it for short pages (_fit_texts)
    a, b = seg.start_bit, seg.end_bit
    rep = f"{_fmt(t.repair[0])}-{_fmt(t.repair[1])} mm" if t.kind == "repair" else ""
    full, short = [], []
    if rep:
        full.append(f"REPAIR PATCH for {rep} (marks)")
        short.append(f"REPAIR {rep}")
    full.append(f"PLIM family {t.degree} ID {t.ident} poly 0x{t.poly:X}")
    short.append(f"PLIM {t.degree}/{t.ident} 0x{t.poly:X}")
    full.append(f"pitch {_fmt(p)} mm")
    short.append(f"{_fmt(p)} mm")
    full.append(f"bits {a}-{b - 1} ({_fmt(a * p)}-{_fmt(b * p)} mm)")
    short.append(f"bits {a}-{b - 1}")
    if n_segments > 1:
        full.append(f"segment {seg.index}/{n_segments}")
        short.append(f"{seg.index}/{n_segments}")
    if seg.index < n_segments:
        full.append(f"join at bit {seg.own_end_bit} (mark), overlap {seg.overlap_bits} bits")
        short.append(f"join {seg.own_end_bit}")
    indent = INFO_INDENT if seg.index > 1 else 0.0
    seg.info_variants = ["   ".join(full), "  ".join(short)]
    seg.texts.append(Text(seg.x0 + indent, seg.y0 + INFO_BASE, INFO_SIZE,
                          seg.info_variants[0], "start", "info"))


def _draw_footer(t: TapeLayout, pg: Page, n_pages: int) -> None:
    m = t.page_spec.margin
    yf = pg.height - m - FOOTER_H
    x = m
    pg.rects.append(Rect(x, yf + 2.0, SCALE_MM, 1.0, "scale"))
    pg.rects.append(Rect(x, yf + 0.5, SCALE_END_W, 4.0, "scale"))
    pg.rects.append(Rect(x + SCALE_MM - SCALE_END_W, yf + 0.5, SCALE_END_W, 4.0, "scale"))
    page = [f"page {pg.number}/{n_pages}"] if n_pages > 1 else []
    segs = pg.segments
    bits = [f"bits {segs[0].start_bit}-{segs[-1].end_bit - 1}"]
    # the longest that fits beside the bar: on a sheet or roll down to the
    # page number alone (shrinking to MIN_TEXT_SIZE in _fit_texts); a page
    # sized to the tape grows to hold the third if none fits at full size
    variants = [["100 mm scale bar: print at 100 % (no fit to page) and check it"] + page + bits,
                ["100 mm: print at 100 %, check it"] + page + bits,
                ["100 mm: print at 100 %"] + page,
                page]
    tx = x + SCALE_MM + 3.0
    sized = t.page_spec.name == "tape"
    if sized:   # first as wide as the strips' texts need
        right = max(tx.bbox()[2] for seg in pg.segments for tx in seg.texts)
        pg.width = max(pg.width, math.ceil((right + m) * 10) / 10)
    avail = pg.width - m - tx
    size = FOOT_SIZE if sized else MIN_TEXT_SIZE
    for words in variants[:3] if sized else variants:
        text = "   ".join(words)
        if not words or CHAR_W * size * len(text) <= avail + 1e-9:
            break
    if sized and CHAR_W * size * len(text) > avail + 1e-9:
        pg.width = math.ceil((tx + CHAR_W * size * len(text) + m) * 10) / 10
    if text:
        pg.texts.append(Text(tx, yf + 2.0 + 0.5 + 0.36 * FOOT_SIZE, FOOT_SIZE, text,
                             "start", "caption"))


def _check_format(t: TapeLayout, fmt: Optional[str], dpi: float) -> None:
    if fmt == "pdf":
        for pg in t.pages[:1]:
            w, h = pg.physical_size
            if max(w, h) > PDF_MAX_MM:
                raise TapeError(
                    f"a PDF page can be at most {_fmt(PDF_MAX_MM)} mm long and this one would be "
                    f"{_fmt(max(w, h))} mm: split it with --page A4, Letter or roll:WIDTHxLENGTH")
    if fmt == "png":
        dpi = _finite("--dpi", dpi)
        if not 0 < dpi <= 9600:
            raise TapeError(f"--dpi must be in (0, 9600] (got {dpi:g})")
        ppb = t.pitch * dpi / 25.4
        if ppb < MIN_PX_PER_BIT:
            raise TapeError(
                f"--dpi {dpi:g} gives {ppb:.2f} pixels per bit at pitch {_fmt(t.pitch)} mm: "
                f"at least {MIN_PX_PER_BIT:g} are needed (raise --dpi)")
        w, h = t.pages[0].physical_size
        px = round(w * dpi / 25.4) * round(h * dpi / 25.4)
        if px > PNG_MAX_PIXELS:
            raise TapeError(
                f"a {_fmt(w)} x {_fmt(h)} mm page at {dpi:g} dpi is {px / 1e6:.0f} Mpixel "
                f"(at most {PNG_MAX_PIXELS / 1e6:.0f}): lower --dpi or split with --page")


# ------------------------------------------------------------------ manifest


def output_entry(fmt: str, files: Seq[str], dpi: Optional[float] = None) -> dict:
    """One entry of a manifest's "outputs": a format and its files (names
    relative to the manifest's directory), with the dpi of a PNG."""
    e = {"format": fmt, "files": [os.path.basename(f) for f in files]}
    if fmt == "png" and dpi is not None:
        e["dpi"] = dpi
    return e


def manifest(t: TapeLayout, files: Seq[str] = (), fmt: Optional[str] = None,
             dpi: Optional[float] = None, outputs: Optional[Seq[dict]] = None) -> dict:
    """The manifest (docs/conventions.md section 7): what the sensor is configured from.
    'family', 'id', 'polynomial', 'pitch_mm'/'pitch_um' are read by
    plim-detect --tape and plim.manifest. "outputs" lists every printed
    file it describes, by format (``outputs``, else the one output fmt with
    ``files``); "files" is all of them."""
    from . import __version__ as ver

    if outputs is None:
        outputs = [output_entry(fmt, files, dpi)] if fmt else []
    spec = t.page_spec
    segs = t.segments
    pw, ph = t.pages[0].physical_size
    out = {
        "family": t.degree,
        "id": t.ident,
        "polynomial": f"0x{t.poly:X}",
        "polynomial_binary": sq.poly_binary(t.poly, t.degree),
        "period": t.period,
        "pitch_mm": t.pitch,
        "pitch_um": int(round(t.pitch * 1000)),
        "start_bit": t.start_bit,
        "bits": t.count,
        "end_bit": t.end_bit,
        "start_mm": round(t.start_bit * t.pitch, 9),
        "end_mm": round(t.end_bit * t.pitch, 9),
        "kind": t.kind,
        "height_mm": t.height,
        "quiet_mm": t.quiet,
        "label_every_mm": t.label_every,
        "tick_every_mm": t.tick_every,
        "overlap_mm": t.overlap,
        "overlap_bits": t.overlap_bits,
        "min_feature_mm": t.min_feature,
        "outputs": [dict(o) for o in outputs],
        "files": [f for o in outputs for f in o["files"]],
        "page": {"name": spec.name, "width_mm": round(pw, 6), "height_mm": round(ph, 6),
                 "rotated": spec.rotated, "margin_mm": spec.margin,
                 "tape_frame_mm": [round(t.pages[0].width, 6), round(t.pages[0].height, 6)]},
        "pages": len(t.pages),
        "segment_count": len(segs),
        "first_segment_own_bits": segs[0].own_end_bit - segs[0].start_bit,
        "segment_own_bits": (segs[1].own_end_bit - segs[1].start_bit) if len(segs) > 2
                            else segs[-1].own_end_bit - segs[-1].start_bit,
        "rows_per_page": max(len(p.segments) for p in t.pages),
        "segments_rule": "segment 1 owns bits [start_bit, start_bit + first_segment_own_bits), "
                         "each later one the next segment_own_bits (the last up to end_bit); "
                         "all but the last print overlap_bits more; segment i (from 1) is "
                         "row (i-1) % rows_per_page + 1 of page (i-1) // rows_per_page + 1",
        "segments": [{
            "index": s.index, "page": s.page, "row": s.row,
            "start_bit": s.start_bit, "end_bit": s.end_bit, "bits": s.bits,
            "own_end_bit": s.own_end_bit, "overlap_bits": s.overlap_bits,
            "x_mm": round(s.x0, 9), "band_y_mm": [round(s.band_y0, 9), round(s.band_y1, 9)],
            "strip_y_mm": [round(s.y0, 9), round(s.y1, 9)],
        } for s in segs],
        "joins": "segment i+1 starts at segment i's own_end_bit; segment i prints "
                 "overlap_bits more: cut segment i+1 at its start mark and lay it on "
                 "segment i's join mark",
        "geometry": "tape frame: x along the tape, y down, mm from the page's top left; "
                    "bit k of a segment is [x_mm + (k - start_bit) * pitch_mm, +pitch_mm); "
                    "rotated pages map tape frame (x, y) to physical (tape_frame height - y, x)",
        "created_by": f"plim tape (plim {ver})",
        "created_utc": datetime.datetime.now(datetime.timezone.utc)
                       .replace(microsecond=0).isoformat(),
    }
    if t.repair is not None:
        out["repair"] = {"from_mm": t.repair[0], "to_mm": t.repair[1],
                         "overlap_mm": t.overlap}
    return out


# ------------------------------------------------------------------ atomic files


class _Staging:
    """Temporary files in the target directories, renamed into place together
    by commit(); abort() (or an exception in a with block) removes them."""

    def __init__(self):
        self.items: List[Tuple[str, str]] = []

    def new(self, final: str) -> str:
        d = os.path.dirname(os.path.abspath(final))
        if not os.path.isdir(d):
            raise TapeWriteError(f"cannot write {final}: no directory {d}")
        try:
            fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(final) + ".",
                                       suffix=".tmp", dir=d)
        except OSError as e:
            raise TapeWriteError(f"cannot write {final}: {e.strerror}") from None
        os.close(fd)
        self.items.append((tmp, final))
        return tmp

    def commit(self) -> None:
        mask = os.umask(0)
        os.umask(mask)
        final = ""
        try:
            for tmp, final in self.items:
                os.chmod(tmp, 0o666 & ~mask)
            for tmp, final in self.items:
                os.replace(tmp, final)
        except OSError as e:
            self.abort()
            raise TapeWriteError(f"cannot write {final}: {e.strerror}") from None
        self.items = []

    def abort(self) -> None:
        for tmp, _ in self.items:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        self.items = []

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.abort()
        return False


def _staged(writer):
    """Run writer(layout, path, stage, ...) in its own staging unless one is given."""
    def run(layout, path, *a, stage: Optional[_Staging] = None, **kw):
        if stage is not None:
            return writer(layout, path, stage, *a, **kw)
        with _Staging() as st:
            try:
                return writer(layout, path, st, *a, **kw)
            except OSError as e:
                raise TapeWriteError(f"cannot write {path}: {e.strerror or e}") from None
    run.__name__ = writer.__name__.lstrip("_")
    run.__doc__ = writer.__doc__
    return run


# ------------------------------------------------------------------ writers

MM_PT = 72.0 / 25.4


def _pdf_writer(t: TapeLayout, path: str, stage: _Staging) -> List[str]:
    """One PDF, one page per layout page, at the physical page size, vector."""
    from reportlab.pdfgen import canvas as rl_canvas

    tmp = stage.new(path)
    first = t.pages[0]
    pw, ph = first.physical_size
    c = rl_canvas.Canvas(tmp, pagesize=(pw * MM_PT, ph * MM_PT), pageCompression=1)
    c.setTitle(f"PLIM tape, family {t.degree} ID {t.ident}, bits {t.start_bit}-{t.end_bit - 1}")
    c.setAuthor("plim tape")
    c.setCreator("plim tape")
    c.setSubject(f"pitch {_fmt(t.pitch)} mm, print at 100 %")
    c.setViewerPreference("PrintScaling", "None")
    for pg in t.pages:
        pw, ph = pg.physical_size
        c.setPageSize((pw * MM_PT, ph * MM_PT))
        H = pg.height  # tape frame height, mm
        if pg.rotated:
            # tape (x, y) -> physical (H - y, x), y down -> PDF (H - y, L - x), y up
            def rect(r: Rect, L=pg.width, H=H):
                c.rect((H - r.y - r.h) * MM_PT, (L - r.x - r.w) * MM_PT,
                       r.h * MM_PT, r.w * MM_PT, stroke=0, fill=1)

            def place(x, y, L=pg.width, H=H):
                c.translate((H - y) * MM_PT, (L - x) * MM_PT)
                c.rotate(-90)
        else:
            def rect(r: Rect, H=H):
                c.rect(r.x * MM_PT, (H - r.y - r.h) * MM_PT, r.w * MM_PT, r.h * MM_PT,
                       stroke=0, fill=1)

            def place(x, y, H=H):
                c.translate(x * MM_PT, (H - y) * MM_PT)
        c.setFillGray(0)
        texts: List[Text] = []
        for seg in pg.segments:
            for r in seg.rects:
                rect(r)
            texts += seg.texts
        for r in pg.rects:
            rect(r)
        texts += pg.texts
        for tx in texts:
            c.saveState()
            place(tx.x, tx.y)
            c.setFont("Helvetica", tx.size * MM_PT)
            draw = {"start": c.drawString, "middle": c.drawCentredString,
                    "end": c.drawRightString}[tx.anchor]
            draw(0, 0, tx.text)
            c.restoreState()
        c.showPage()
    c.save()
    return [path]


def _r6(v: float) -> float:
    return round(v, 6) + 0.0


def _svg_writer(t: TapeLayout, path: str, stage: _Staging) -> List[str]:
    """One SVG per page (FILE-1.svg, ... when there are several), sized in mm,
    viewBox in mm, so 1 user unit = 1 mm."""
    import drawsvg as draw

    paths = page_paths(path, len(t.pages), "svg")
    for pg, out in zip(t.pages, paths):
        pw, ph = pg.physical_size
        d = draw.Drawing(_r6(pw), _r6(ph))
        d.set_render_size(f"{_r6(pw)}mm", f"{_r6(ph)}mm")
        d.append(draw.Title(f"PLIM tape, family {t.degree} ID {t.ident} "
                            f"(0x{t.poly:X}), pitch {_fmt(t.pitch)} mm, page {pg.number}/"
                            f"{len(t.pages)}: print at 100 %"))
        d.append(draw.Rectangle(0, 0, _r6(pw), _r6(ph), fill="white", class_="paper"))
        if pg.rotated:
            g = draw.Group(transform=f"matrix(0 1 -1 0 {_r6(pg.height)} 0)")
        else:
            g = draw.Group()
        texts: List[Text] = []
        rects: List[Rect] = []
        for seg in pg.segments:
            sg = draw.Group(class_="segment", id=f"segment-{seg.index}")
            for r in seg.rects:
                sg.append(draw.Rectangle(_r6(r.x), _r6(r.y), _r6(r.w), _r6(r.h),
                                         fill="black", class_=r.kind))
            for tx in seg.texts:
                sg.append(_svg_text(draw, tx))
            g.append(sg)
        rects += pg.rects
        texts += pg.texts
        for r in rects:
            g.append(draw.Rectangle(_r6(r.x), _r6(r.y), _r6(r.w), _r6(r.h),
                                    fill="black", class_=r.kind))
        for tx in texts:
            g.append(_svg_text(draw, tx))
        d.append(g)
        tmp = stage.new(out)
        with open(tmp, "w", encoding="utf-8") as f:
            d.as_svg(f)
    return paths


def _svg_text(draw, tx: Text):
    return draw.Text(tx.text, _r6(tx.size), _r6(tx.x), _r6(tx.y), fill="black",
                     font_family="Helvetica, Arial, sans-serif", text_anchor=tx.anchor,
                     class_=tx.kind)


def raster_page(t: TapeLayout, pg: Page, dpi: float) -> np.ndarray:
    """A page as an 8-bit grey image (white 255, black 0), physical
    orientation. Edges on each segment at x0px + round((x - x0) dpi/25.4),
    x0px = round(x0 dpi/25.4): bar k's edge is exactly round(k p dpi/25.4)
    pixels from the segment's first bit."""
    import cv2

    s = dpi / 25.4
    W, H = round(pg.width * s), round(pg.height * s)
    img = np.full((H, W), 255, dtype=np.uint8)

    def fill(rects: Seq[Rect], ox: float) -> None:
        X0 = round(ox * s)
        for r in rects:
            xa = X0 + round((r.x - ox) * s)
            xb = X0 + round((r.x + r.w - ox) * s)
            ya, yb = round(r.y * s), round((r.y + r.h) * s)
            xb, yb = max(xb, xa + 1), max(yb, ya + 1)
            img[max(ya, 0):max(yb, 0), max(xa, 0):max(xb, 0)] = 0

    font = cv2.FONT_HERSHEY_SIMPLEX
    (_, cap1), _ = cv2.getTextSize("H", font, 1.0, 1)

    def text(tx: Text) -> None:
        cap_px = ASCENT * 0.96 * tx.size * s
        scale = cap_px / cap1
        thick = max(1, int(round(cap_px / 14)))
        (w, _), _ = cv2.getTextSize(tx.text, font, scale, thick)
        bx0, _, bx1, _ = tx.bbox()
        if w > (bx1 - bx0) * s:     # never wider than the layout made room for
            scale *= (bx1 - bx0) * s / w
            (w, _), _ = cv2.getTextSize(tx.text, font, scale, thick)
        x = tx.x * s - {"start": 0, "middle": w / 2, "end": w}[tx.anchor]
        cv2.putText(img, tx.text, (int(round(x)), int(round(tx.y * s))), font, scale, 0,
                    thick, cv2.LINE_AA)

    for seg in pg.segments:
        fill(seg.rects, seg.x0)
    fill(pg.rects, 0.0)
    for seg in pg.segments:
        for tx in seg.texts:
            text(tx)
        # text antialiasing must never reach the band: restore it exactly
        band = slice(round(seg.band_y0 * s), round(seg.band_y1 * s))
        img[band, :] = 255
        fill([r for r in seg.rects if r.kind == "bar"], seg.x0)
    for tx in pg.texts:
        text(tx)
    if pg.rotated:
        img = np.ascontiguousarray(np.rot90(img, -1))
    return img


def _png_with_dpi(img: np.ndarray, dpi: float) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover
        raise TapeWriteError("PNG encoding failed")
    data = buf.tobytes()
    ppm = int(round(dpi / 0.0254))
    body = b"pHYs" + ppm.to_bytes(4, "big") * 2 + b"\x01"
    chunk = (9).to_bytes(4, "big") + body + (zlib.crc32(body) & 0xFFFFFFFF).to_bytes(4, "big")
    ihdr_end = 8 + 4 + 4 + 13 + 4  # signature, IHDR length, type, data, CRC
    return data[:ihdr_end] + chunk + data[ihdr_end:]


def _png_writer(t: TapeLayout, path: str, stage: _Staging, dpi: float = 600.0) -> List[str]:
    """One grey PNG per page at dpi (the pHYs chunk records it)."""
    _check_format(t, "png", dpi)
    paths = page_paths(path, len(t.pages), "png")
    for pg, out in zip(t.pages, paths):
        data = _png_with_dpi(raster_page(t, pg, dpi), dpi)
        tmp = stage.new(out)
        with open(tmp, "wb") as f:
            f.write(data)
    return paths


def _manifest_writer(t: TapeLayout, path: str, stage: _Staging, files: Seq[str] = (),
                     fmt: Optional[str] = None, dpi: Optional[float] = None,
                     outputs: Optional[Seq[dict]] = None) -> List[str]:
    """The manifest as JSON at path (normally manifest_path(output))."""
    tmp = stage.new(path)
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(manifest_text(t, files, fmt, dpi, outputs))
    return [path]


def manifest_text(t: TapeLayout, files: Seq[str] = (), fmt: Optional[str] = None,
                  dpi: Optional[float] = None, outputs: Optional[Seq[dict]] = None) -> str:
    """The manifest as JSON text, at most MANIFEST_MAX bytes (plim-detect
    reads 64 KiB): a tape of many segments lists the rule they follow
    instead of each one."""
    m = manifest(t, files, fmt, dpi, outputs)
    text = json.dumps(m, indent=2) + "\n"
    if len(text.encode()) > MANIFEST_MAX:
        m["segments"] = None
        text = json.dumps(m, indent=2) + "\n"
    return text


write_pdf = _staged(_pdf_writer)
write_svg = _staged(_svg_writer)
write_png = _staged(_png_writer)
write_manifest = _staged(_manifest_writer)


# what may differ between two outputs of the same tape
_OUTPUT_FIELDS = ("outputs", "files", "format", "dpi", "created_by", "created_utc")
# the fields a request sets; the others follow from them
_REQUEST_FIELDS = ("family", "id", "polynomial", "pitch_mm", "pitch_um", "kind", "repair",
                   "start_bit", "bits", "height_mm", "quiet_mm", "label_every_mm",
                   "tick_every_mm", "overlap_mm", "min_feature_mm", "page")


def _differences(old: dict, new: dict) -> List[str]:
    """The fields (other than the outputs) in which two manifests differ:
    those a request sets when any of them differ, else the others."""
    new = json.loads(json.dumps(new))
    first, rest = [], []
    for k in list(new) + [k for k in old if k not in new]:
        if k in _OUTPUT_FIELDS or old.get(k) == new.get(k):
            continue
        a, b = old.get(k), new.get(k)
        if isinstance(a, (dict, list)) or isinstance(b, (dict, list)):
            text = f"{k} differ"
        else:
            text = f"{k} {json.dumps(a)} there, {json.dumps(b)} here"
        (first if k in _REQUEST_FIELDS else rest).append(text)
    return first or rest


def _old_outputs(old: dict) -> List[dict]:
    """The outputs an existing manifest lists (one "format" and its "files"
    in manifests written before "outputs")."""
    if isinstance(old.get("outputs"), list):
        return [o for o in old["outputs"] if isinstance(o, dict)
                and isinstance(o.get("format"), str) and isinstance(o.get("files"), list)]
    if isinstance(old.get("format"), str) and isinstance(old.get("files"), list):
        e = {"format": old["format"], "files": old["files"]}
        if "dpi" in old:
            e["dpi"] = old["dpi"]
        return [e]
    return []


def merged_outputs(t: TapeLayout, path: str, fmt: str, files: Seq[str],
                   dpi: Optional[float] = None, force: bool = False) -> List[dict]:
    """The "outputs" of the manifest to write beside ``path``: this output,
    after those of the same tape in an existing manifest (other formats whose
    files are still there). A manifest there that describes another tape, or
    that is not a readable tape manifest, is a ManifestConflictError unless
    ``force`` (then it is replaced)."""
    from . import manifest as mf

    new = output_entry(fmt, files, dpi)
    man = manifest_path(path)
    if force or not os.path.lexists(man):
        return [new]
    fix = "write to another -o name, or add --force to replace it"
    try:
        old = mf.load(man)
        mf.tape_of(old, man)
    except mf.ManifestError as e:
        why = str(e)[len(man) + 2:] if str(e).startswith(man + ": ") else str(e)
        raise ManifestConflictError(f"{man} exists and is not a tape manifest ({why}): "
                                    f"{fix}") from None
    diffs = _differences(old, manifest(t, outputs=[new]))
    if diffs:
        more = f", and {len(diffs) - 4} more" if len(diffs) > 4 else ""
        raise ManifestConflictError(
            f"{man} describes another tape ({'; '.join(diffs[:4])}{more}): {fix}")
    d = os.path.dirname(os.path.abspath(man))
    keep = [o for o in _old_outputs(old) if o["format"] != fmt
            and any(os.path.exists(os.path.join(d, str(f))) for f in o["files"])]
    return keep + [new]


def write(t: TapeLayout, path: str, fmt: Optional[str] = None,
          dpi: float = 600.0, force: bool = False) -> List[str]:
    """Write the output (format from the name unless fmt) and FILE.json
    beside it, all or nothing. Returns the files written, manifest last.

    An existing FILE.json of the same tape keeps its other outputs (the
    manifest then lists this one too); one of another tape is refused
    (ManifestConflictError, nothing written) unless ``force``."""
    fmt = fmt or output_format(path)
    if fmt not in FORMATS:
        raise TapeError(f"unknown output format {fmt!r}: use svg, pdf or png")
    _check_format(t, fmt, dpi)
    outputs = merged_outputs(t, path, fmt, page_paths(path, len(t.pages), fmt),
                             dpi if fmt == "png" else None, force)
    with _Staging() as st:
        try:
            if fmt == "pdf":
                files = write_pdf(t, path, stage=st)
            elif fmt == "svg":
                files = write_svg(t, path, stage=st)
            else:
                files = write_png(t, path, dpi, stage=st)
            man = manifest_path(path)
            write_manifest(t, man, outputs=outputs, stage=st)
        except OSError as e:
            raise TapeWriteError(f"cannot write {path}: {e.strerror or e}") from None
    return list(files) + [man]
