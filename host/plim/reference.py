"""The report's own detector, in numpy: the baseline for benchmarks.

This is a deliberately plain implementation of the method of the source
report (Fiala 2004, sections 3.1-3.5 and 4), used to put numbers side by side
with the fixed-point detector in ``firmware/``. It does what the report
describes and nothing cleverer: no model of blur, illumination or lens, no
sub-pixel edge fitting, no error correction. Where the report is silent or
cannot be taken literally, the choice made is written down below.

Pipeline (report section 3.4), for one line profile p[0..N-1] (sample i
integrates sensor coordinate [i, i+1), bright = large, reference point u = N/2,
docs/conventions.md section 3):

1. **Adaptive threshold.** The report only says "an adaptive thresholding
   technique". A moving *average* is unusable on an m-sequence (the tape has
   runs of up to M equal bits, far longer than any window of a few tens of
   pixels, and inside such a run the average equals the level itself), so this
   uses the classic local-range (Bernsen) threshold over a window of
   ``THRESH_WINDOW`` = 33 pixels: threshold = (local max + local min) / 2
   where the local range is at least ``CONTRAST_MIN`` = 0.3 of the profile's
   range (2nd to 98th percentile); elsewhere the threshold is interpolated
   linearly from the nearest such pixels. A pixel darker than its threshold is
   '1' (black bar, report section 3.1).

2. **Band pass.** Gaussian low pass of the binary signal (sigma
   ``SIGMA_PX`` = 0.6 pixel), then "subtracting each sample from its
   neighbour": d[i] = g[i+1] - g[i], which sits on the pixel boundary i+1.

3. **Dominant frequency and phase (the clock), and how "sample at half the
   dominant frequency with a 90 degree phase shift" is read.**

   *Literal reading fails.* The spectrum of the band-passed signal d of NRZ
   data has no line at all: it is the broad hump |2 sin(pi f T)|^2 * (low
   pass), whose maximum is near f = 1/(2T) (T = pixels per bit) and which is
   exactly *zero* at the bit rate 1/T. Measured on clean synthetic m-sequence
   profiles (N=1024), its peak lies at 2.0-2.8 T for T = 2.5..5 and at about
   0.7 T for T = 8..12 (where the low pass cuts the hump), and it moves from
   profile to profile; sampling at half of that frequency (every 4-5 T) or at
   that frequency gives no usable bits at any T.

   *Reading used* (the standard "clock recovery" the report names, and what
   its Figure 5 shows: "dominant freq=77 period=3.116883" on a strip whose
   decoded sequence has 77 bits, i.e. the dominant period *is* the bit
   period): the DFT is taken of the *edge-energy train* e = d^2 (the squared
   band-passed signal, an impulse at every edge), which has a spectral line at
   the edge-grid rate 1/T. That line is the report's "dominant edge
   frequency". Its harmonics h/T are lines too, so a peak at f_p is replaced by
   f_p/h (h = 4, 3, 2, largest first) when every line j*f_p/h, j < h, is at
   least ``HARMONIC_MIN`` = 0.7 of the peak (measured by direct DFT at those
   frequencies). The search band is 2.5..12 pixels per bit (widened by 3 %
   so that the ends of the range are inside it); the peak bin is
   refined by parabolic interpolation of the DFT magnitudes, and the phase is
   that of the DFT of e at the refined frequency, referred to u = N/2, which
   gives the edge grid (edges at x_e + n T).
   The "90 degree phase shift at half the dominant frequency": the
   fundamental of the alternating pattern 0101... has half the edge rate, its
   zero crossings are on the edges and its extremes (peaks *and* troughs,
   i.e. one per bit) are 90 degrees of that half-rate carrier = half a bit
   away from the edges. So the signal is sampled once per bit, at the centres
   x_e + (n + 1/2) T of the edge grid, across the whole profile.

4. **Bits.** The binary signal of step 1 is sampled at those centres (the
   pixel containing the sampling point): '1' = dark.

5. **len_check search (report sections 3.1, 3.5).** A run of at least
   len_check consecutive bits in which every (M+1)-bit window, ANDed with the
   generating polynomial (written a_0..a_M MSB first, docs/conventions.md section 1), has
   even parity, *and* which contains no M consecutive zeros (an m-sequence
   never does; without this test a white stretch of tape, all zeros, would
   pass every parity check). Such a run is exactly a piece of the sequence,
   and the report's false-positive rate (2^M - 1) / 2^len_check counts its
   len_check *bits*. It is tried on the bits as read and reversed (a tape seen
   reversed reads as the sequence of the reciprocal polynomial); the longest
   run wins.

6. **Position (report section 4).** An M-bit window from the middle of the
   run is located with :meth:`plim.sequence.Sequence.locate`, giving the tape
   bit K of grid cell 0; the bit cells are [j, j+1) in the grid coordinate
   G(u) = (u - e_0) / T (e_0 = left edge of cell 0). Forward, cell j covers tape
   bit K + j and the tape coordinate is K + G; reverse, cell j covers tape bit
   K - j, spanning tape (K - j, K - j + 1], and the coordinate is K + 1 - G.
   The position is the coordinate at G(N/2), modulo the period.

Measured on clean synthetic profiles (exact pixel integration, N = 256..4096,
2.5..12 pixels per bit, both directions): always found, position error at most
0.06 bit (rms 0.01) for non-integer pixels per bit; with an integer number of
pixels per bit every edge quantises to the same pixel phase and the error
grows to at most about 0.16 bit (the thresholded edges carry no sub-pixel
information: the method's own limit). About 2 ms per profile: numpy
throughout, a window located by a table of the sequence (made once per
sequence, up to degree TABLE_MAX_DEGREE) and the expected bits sliced from
one period of it (tools/dev/bench_reference.py).

Results (``detect``): ``bits`` is the number of bits decoded across the
profile, ``errors`` how many of them disagree with the sequence at the located
offset, ``quality`` = 1 - errors / bits. ``status``: ``ok``; ``bad_input``
(not a 1-D real array of 128..4096 finite samples); ``no_tape`` (no contrast
or no edge line in the band); ``not_found`` (no run of len_check bits).
"""

from __future__ import annotations

import functools
from typing import Dict, Iterable, List, Optional, Tuple

import numpy as np

from .sequence import Sequence, SequenceError, family_size, id_of_poly, poly_for_id, reciprocal

MIN_SAMPLES = 128
MAX_SAMPLES = 4096
PPB_MIN = 2.5
PPB_MAX = 12.0
THRESH_WINDOW = 33
CONTRAST_MIN = 0.3
SIGMA_PX = 0.6
HARMONIC_MIN = 0.7
BAND_MARGIN = 1.03  # the search band reaches 3 % beyond 2.5..12 pixels per bit


@functools.lru_cache(maxsize=256)
def _sequence(degree: int, poly: int) -> Sequence:
    return Sequence(degree, poly=poly)


TABLE_MAX_DEGREE = 20  # larger families locate by discrete logarithm (2^M table entries)


@functools.lru_cache(maxsize=64)
def _tables(degree: int, poly: int) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """(bits, index) of a sequence, made once: one period of its bits from
    s[0], and for each M-bit window value w = sum_j s[k+j] << j its bit
    index k (-1 for w = 0, which no m-sequence contains; None above
    TABLE_MAX_DEGREE). A window of the sequence is then a slice and a
    window's position one lookup, where Sequence.window steps the register
    per bit and Sequence.locate takes a discrete logarithm."""
    seq = _sequence(degree, poly)
    bits = seq.full()
    bits.setflags(write=False)
    if degree > TABLE_MAX_DEGREE:
        return bits, None
    wins = _windows(np.concatenate([bits, bits[:degree - 1]]), degree)
    index = np.full(1 << degree, -1, dtype=np.int64)
    index[wins] = np.arange(seq.period, dtype=np.int64)
    index.setflags(write=False)
    return bits, index


def _window(seq: Sequence, start: int, count: int) -> np.ndarray:
    """count bits from s[start] (wrapping): Sequence.window by table."""
    bits, _ = _tables(seq.degree, seq.poly)
    return np.take(bits, start + np.arange(count, dtype=np.int64), mode="wrap")


# --------------------------------------------------------------------------
# Input


def _check_profile(profile) -> Optional[np.ndarray]:
    """The profile as float64, or None when it is not a usable line profile."""
    try:
        a = np.asarray(profile)
    except Exception:  # ragged lists and the like
        return None
    if a.ndim != 1 or a.dtype.kind not in "iuf":
        return None
    if not MIN_SAMPLES <= a.size <= MAX_SAMPLES:
        return None
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        return None
    return a


# --------------------------------------------------------------------------
# Stages 1-4: threshold, band pass, clock, bits


def _threshold(p: np.ndarray) -> Optional[np.ndarray]:
    """Bernsen local-range threshold; True = dark. None when flat."""
    lo, hi = np.percentile(p, [2.0, 98.0])
    span = hi - lo
    if not span > 1e-9 * max(1.0, float(np.max(np.abs(p)))):
        return None
    h = THRESH_WINDOW // 2
    win = np.lib.stride_tricks.sliding_window_view(np.pad(p, h, mode="edge"), 2 * h + 1)
    mx = win.max(axis=1)
    mn = win.min(axis=1)
    ok = (mx - mn) >= CONTRAST_MIN * span
    if not ok.any():
        return None
    idx = np.arange(p.size)
    thr = np.interp(idx, idx[ok], 0.5 * (mx[ok] + mn[ok]))
    return p < thr


def _gauss(b: np.ndarray, sigma: float) -> np.ndarray:
    r = max(1, int(np.ceil(3 * sigma)))
    x = np.arange(-r, r + 1)
    k = np.exp(-0.5 * (x / sigma) ** 2)
    k /= k.sum()
    return np.convolve(np.pad(b, r, mode="edge"), k, mode="valid")


def _clock(dark: np.ndarray) -> Optional[Tuple[float, float]]:
    """(pixels per bit T, sensor coordinate of one edge of the grid) or None."""
    n = dark.size
    d = np.diff(_gauss(dark.astype(np.float64), SIGMA_PX))
    e = d * d
    if not e.any():
        return None
    e = e - e.mean()
    x = np.arange(1, n, dtype=np.float64) - n / 2.0  # d[i] sits on boundary i+1
    length = e.size
    mag = np.abs(np.fft.rfft(e))
    fmin = 1.0 / (PPB_MAX * BAND_MARGIN)
    fmax = BAND_MARGIN / PPB_MIN
    kmin = max(2, int(np.floor(length * fmin)))
    kmax = min(mag.size - 2, int(np.ceil(length * fmax)))
    if kmax < kmin:
        return None
    k = kmin + int(np.argmax(mag[kmin:kmax + 1]))
    a, b, c = mag[k - 1], mag[k], mag[k + 1]
    den = a - 2 * b + c
    off = 0.5 * (a - c) / den if den < 0 else 0.0
    fp = (k + float(np.clip(off, -0.5, 0.5))) / length

    def dft(f: float) -> complex:
        return complex(np.sum(e * np.exp(-2j * np.pi * f * x)))

    zp = abs(dft(fp))
    if zp <= 0:
        return None
    f0 = fp
    for h in (4, 3, 2):
        if fp / h < fmin:
            continue
        if all(abs(dft(j * fp / h)) >= HARMONIC_MIN * zp for j in range(1, h)):
            f0 = fp / h
            break
    z0 = dft(f0)
    if z0 == 0:
        return None
    ppb = 1.0 / f0
    # e ~ cos(2 pi f0 (x - x_e)) with Z = sum e exp(-2 pi i f0 x): x_e = -arg(Z)/(2 pi f0)
    edge = n / 2.0 - np.angle(z0) / (2 * np.pi * f0)
    return ppb, edge


def _sample(dark: np.ndarray, ppb: float, edge: float) -> Tuple[np.ndarray, float]:
    """Bits at the cell centres across the profile and e_0, the left edge of cell 0."""
    n = dark.size
    first = edge + 0.5 * ppb
    first -= np.floor(first / ppb) * ppb  # first centre in [0, ppb)
    centres = first + ppb * np.arange(int(np.floor((n - first) / ppb - 1e-12)) + 1)
    centres = centres[centres < n]
    bits = dark[np.floor(centres).astype(np.int64)].astype(np.uint8)
    return bits, first - 0.5 * ppb


def _front_end(p: np.ndarray):
    dark = _threshold(p)
    if dark is None:
        return None
    clk = _clock(dark)
    if clk is None:
        return None
    ppb, edge = clk
    bits, e0 = _sample(dark, ppb, edge)
    return bits, ppb, e0


# --------------------------------------------------------------------------
# Stage 5: the len_check search


def _windows(bits: np.ndarray, width: int) -> np.ndarray:
    """Packed windows w[t] = sum_j bits[t+j] << j, t = 0..len-width."""
    if bits.size < width:
        return np.zeros(0, dtype=np.int64)
    v = np.lib.stride_tricks.sliding_window_view(bits.astype(np.int64), width)
    return v @ (np.int64(1) << np.arange(width, dtype=np.int64))


def _parity(v: np.ndarray) -> np.ndarray:
    v = v.copy()
    for s in (16, 8, 4, 2, 1):
        v ^= v >> s
    return v & 1


def _runs(bits: np.ndarray, degree: int, masks: np.ndarray, len_check: int):
    """Maximal satisfied runs per mask: list (per mask) of [(start, length)]."""
    m = degree
    w = _windows(bits, m + 1)
    out: List[List[Tuple[int, int]]] = [[] for _ in range(len(masks))]
    if not w.size:
        return out
    low = (1 << m) - 1
    nonzero = ((w & low) != 0) & ((w >> 1) != 0)  # neither M-bit window is zero
    good = (_parity(w[None, :] & masks[:, None]) == 0) & nonzero[None, :]
    pad = np.zeros((len(masks), 1), dtype=bool)
    edges = np.diff(np.concatenate([pad, good, pad], axis=1).astype(np.int8), axis=1)
    for i in range(len(masks)):
        starts = np.flatnonzero(edges[i] == 1)
        ends = np.flatnonzero(edges[i] == -1)
        for s, e in zip(starts, ends):
            length = int(e - s) + m  # e - s windows of M+1 bits
            if length >= len_check:
                out[i].append((int(s), length))
    return out


def _locate(seq: Sequence, bits: np.ndarray, start: int, length: int) -> int:
    """Sequence index of bit 0 of `bits` (read forward), from the middle of a run."""
    m = seq.degree
    ws = start + (length - m) // 2
    _, index = _tables(m, seq.poly)
    if index is None:
        k = seq.locate([int(b) for b in bits[ws:ws + m]])
    else:
        w = int(bits[ws:ws + m].astype(np.int64) @ (np.int64(1) << np.arange(m, dtype=np.int64)))
        k = int(index[w])
        if k < 0:
            raise SequenceError(f"window must be a nonzero {m}-bit value (got {w})")
    return (k - ws) % seq.period


# --------------------------------------------------------------------------
# Public API


def _result(status: str, **kw) -> Dict:
    r = {"valid": False, "position_um": None, "bit_index": None, "ppb": None,
         "direction": None, "quality": 0.0, "bits": 0, "errors": 0, "status": status}
    r.update(kw)
    return r


def _check_len(len_check: int, degree: int) -> int:
    if not isinstance(len_check, (int, np.integer)) or len_check < degree + 1:
        raise ValueError(f"len_check must be an integer >= M+1 = {degree + 1} (got {len_check})")
    return int(len_check)


def detect(profile, degree: int = 16, poly: Optional[int] = 0x1002D,
           pitch_mm: float = 1.0, len_check: int = 32) -> Dict:
    """Position of the configured tape under the reference point (module doc).

    ``poly`` None means ID 0 of the family. Returns a dict with ``valid``,
    ``position_um``, ``bit_index``, ``ppb``, ``direction``, ``quality``,
    ``bits``, ``errors``, ``status`` and, when valid, ``position_bits`` and
    ``run`` (first and last bit index, in profile order, of the satisfied run).
    """
    if poly is None:
        poly = poly_for_id(degree, 0)
    seq = _sequence(int(degree), int(poly))
    len_check = _check_len(len_check, seq.degree)
    p = _check_profile(profile)
    if p is None:
        return _result("bad_input")
    fe = _front_end(p)
    if fe is None:
        return _result("no_tape")
    bits, ppb, e0 = fe
    nb = int(bits.size)
    base = {"ppb": float(ppb), "bits": nb}
    if nb < len_check:
        return _result("not_found", **base)
    mask = np.array([seq.recip], dtype=np.int64)
    best = None  # (length, -distance from centre, direction, start-in-read-order, bits read)
    for direction, b in (("forward", bits), ("reverse", bits[::-1])):
        for s, length in _runs(b, seq.degree, mask, len_check)[0]:
            mid = s + length / 2.0 if direction == "forward" else nb - s - length / 2.0
            key = (length, -abs(mid - nb / 2.0))
            if best is None or key > best[0]:
                best = (key, direction, s, length, b)
    if best is None:
        return _result("not_found", **base)
    _, direction, s, length, b = best
    k_read = _locate(seq, b, s, length)  # tape bit of read-order cell 0
    g = (p.size / 2.0 - e0) / ppb  # grid coordinate of the reference point
    per = seq.period
    if direction == "forward":
        k0 = k_read
        coord = k0 + g
        expected = _window(seq, k0, nb)
        run = (s, s + length - 1)
    else:
        k0 = (k_read + nb - 1) % per  # tape bit of profile cell 0
        coord = k0 + 1.0 - g
        expected = _window(seq, (k0 - nb + 1) % per, nb)[::-1]
        run = (nb - s - length, nb - s - 1)
    pos = float(coord % per)
    errors = int(np.count_nonzero(expected != bits))
    return {
        "valid": True,
        "position_um": pos * pitch_mm * 1000.0,
        "position_bits": pos,
        "bit_index": int(np.floor(pos)) % per,
        "ppb": float(ppb),
        "direction": direction,
        "quality": float(1.0 - errors / nb),
        "bits": nb,
        "errors": errors,
        "status": "ok",
        "run": run,
    }


def _resolve_families(families: Iterable) -> List[Tuple[int, int, int]]:
    """[(degree, id, poly)] from (degree, poly-or-id-or-None) pairs."""
    out = []
    for degree, which in families:
        degree = int(degree)
        if which is None:
            out.extend((degree, i, poly_for_id(degree, i)) for i in range(family_size(degree)))
        elif int(which) >> degree:  # an (M+1)-bit word with the x^M term: a polynomial
            out.append((degree, id_of_poly(int(which), degree), int(which)))
        else:
            out.append((degree, int(which), poly_for_id(degree, int(which))))
    seen = set()
    return [f for f in out if not (f in seen or seen.add(f))]


def detect_markers(profile, families=((7, None),), len_check: int = 27) -> List[Dict]:
    """Every loaded marker found in the profile (report sections 3.2-3.5).

    ``families``: (degree, poly or ID or None) pairs; None loads every ID of the
    degree; a value with the x^M bit set is a polynomial, a smaller one an ID.
    Each hit: ``id``, ``degree``, ``poly``, ``direction``, ``first_sample`` and
    ``last_sample`` (the pixels covered by the satisfied run's bit cells),
    ``first_bit``/``last_bit`` (cell indices in profile order), ``length``
    (bits), ``ppb``, ``start_index`` (sequence index of the run's first bit in
    read order). A marker of polynomial P read reversed is the same bit string
    as one of its reciprocal read forward; when both are loaded the forward
    reading is reported and the other is named in ``reverse_alias``.
    The extent is that of the satisfied run, so it reaches into a white margin
    for as many 0 bits as happen to continue the sequence (none when the
    sequence bit beyond the printed end is a 1; up to M-1 after a printed end
    that the sequence continues with zeros, e.g. before s[0] = 1000...).
    A profile that is not usable (see :func:`detect`) gives an empty list.
    """
    fams = _resolve_families(families)
    for degree in {f[0] for f in fams}:
        _check_len(len_check, degree)
    p = _check_profile(profile)
    if p is None:
        return []
    fe = _front_end(p)
    if fe is None:
        return []
    bits, ppb, e0 = fe
    nb = int(bits.size)
    n = p.size
    hits: List[Dict] = []
    for degree in sorted({f[0] for f in fams}):
        group = [f for f in fams if f[0] == degree]
        masks = np.array([_sequence(degree, f[2]).recip for f in group], dtype=np.int64)
        for direction, b in (("forward", bits), ("reverse", bits[::-1])):
            for f, runs in zip(group, _runs(b, degree, masks, len_check)):
                seq = _sequence(degree, f[2])
                for s, length in runs:
                    lo, hi = (s, s + length - 1) if direction == "forward" else (nb - s - length, nb - s - 1)
                    hits.append({
                        "id": f[1], "degree": degree, "poly": f[2], "direction": direction,
                        "first_bit": lo, "last_bit": hi, "length": length,
                        "first_sample": int(max(0, np.floor(e0 + lo * ppb))),
                        "last_sample": int(min(n - 1, np.ceil(e0 + (hi + 1) * ppb) - 1)),
                        "ppb": float(ppb),
                        "start_index": (_locate(seq, b, s, length) + s) % seq.period,
                    })
    # drop a reverse reading that duplicates a forward reading of the reciprocal
    fwd = {(h["degree"], h["poly"], h["first_bit"], h["last_bit"]): h
           for h in hits if h["direction"] == "forward"}
    out = []
    for h in hits:
        if h["direction"] == "reverse":
            twin = fwd.get((h["degree"], reciprocal(h["poly"], h["degree"]), h["first_bit"], h["last_bit"]))
            if twin is not None:
                twin["reverse_alias"] = h["id"]
                continue
        out.append(h)
    out.sort(key=lambda h: (h["first_sample"], h["degree"], h["id"]))
    return out
