"""host/plim/reference.py: the report's method as a numpy baseline."""

import numpy as np
import pytest

from plim import reference as ref
from plim.sequence import Sequence, poly_for_id, reciprocal, id_of_poly

WHITE, BLACK = 20000.0, 1000.0
SEQ16 = Sequence(16, poly=0x1002D)


def render(tape_bits, first_bit, coord, ppb, n=1024, reverse=False):
    """Exact line profile of a bar tape.

    tape_bits[i] is the bit at tape [first_bit + i, first_bit + i + 1); anything
    outside is white. Sensor coordinate u sees tape coordinate
    coord + (u - n/2)/ppb (forward) or coord - (u - n/2)/ppb (reverse); sample i
    is the mean over [i, i+1), computed exactly from the integrated black length.
    """
    u = np.arange(n + 1, dtype=float)
    t = (u - n / 2) / ppb
    t = coord - t if reverse else coord + t
    bits = np.concatenate([[0.0], np.asarray(tape_bits, dtype=float), [0.0]])
    cum = np.concatenate([[0.0], np.cumsum(bits)])
    x = np.clip(t - first_bit + 1, 0, len(bits) - 1e-9)  # bits[0] is the white before
    k = np.floor(x).astype(int)
    black = cum[k] + bits[k] * (x - k)
    frac = np.abs(np.diff(black)) / np.abs(np.diff(t))
    return WHITE + (BLACK - WHITE) * frac


def tape_profile(seq, pos_bits, ppb, n=1024, reverse=False):
    half = n / (2 * ppb) + 3
    lo = int(np.floor(pos_bits - half))
    cnt = int(np.ceil(pos_bits + half)) - lo
    return render(seq.window(lo % seq.period, cnt), lo, pos_bits, ppb, n, reverse)


def test_render_is_exact():
    # 1 bit per 4 samples, tape bit 0 at u = n/2: samples are pure black/white
    p = tape_profile(SEQ16, 0.0 + 1e-12, 4.0, n=128)
    want = np.repeat(SEQ16.window(0, 16), 4)
    assert np.allclose(p[64:128], WHITE + (BLACK - WHITE) * want)


CASES = [(ppb, rev, seed) for ppb in (3.0, 3.4, 4.0, 5.3, 6.0, 7.7, 10.0)
         for rev in (False, True) for seed in range(3)]


@pytest.mark.parametrize("ppb,reverse,seed", CASES)
def test_clean_tape(ppb, reverse, seed):
    rng = np.random.default_rng(1000 * seed + int(ppb * 10) + reverse)
    pos = float(rng.uniform(50, SEQ16.period - 50))
    r = ref.detect(tape_profile(SEQ16, pos, ppb, reverse=reverse))
    assert r["valid"] and r["status"] == "ok"
    assert r["direction"] == ("reverse" if reverse else "forward")
    assert abs(r["position_bits"] - pos) < 0.5
    assert abs(r["position_um"] - pos * 1000.0) < 500.0
    frac = pos - np.floor(pos)
    if 0.2 < frac < 0.8:  # away from a bit boundary the bit index is exact
        assert r["bit_index"] == int(np.floor(pos))
    assert abs(r["ppb"] - ppb) < 0.01 * ppb
    assert r["errors"] <= 2 and r["quality"] > 0.98
    assert r["bits"] >= int(1024 / ppb) - 1


@pytest.mark.parametrize("ppb", [2.5, 12.0])
def test_ends_of_the_range(ppb):
    for reverse in (False, True):
        r = ref.detect(tape_profile(SEQ16, 31234.6, ppb, reverse=reverse))
        assert r["valid"] and r["bit_index"] == 31234
        assert abs(r["position_bits"] - 31234.6) < 0.5


def test_pitch_and_other_family():
    seq = Sequence(18, ident=3)
    r = ref.detect(tape_profile(seq, 100000.3, 4.6), degree=18, poly=seq.poly,
                   pitch_mm=0.5, len_check=40)
    assert r["valid"] and r["bit_index"] == 100000
    assert abs(r["position_um"] - 100000.3 * 500.0) < 250.0


def test_wrong_polynomial_is_not_found():
    p = tape_profile(SEQ16, 12345.5, 5.0)
    other = poly_for_id(16, 7)
    assert ref.detect(p, poly=other)["status"] == "not_found"


def test_noise_is_rejected():
    rng = np.random.default_rng(11)
    valid = 0
    for _ in range(200):
        r = ref.detect(rng.integers(0, 65536, 1024).astype(np.uint16), len_check=32)
        valid += r["valid"]
    # worst case bound (2^16-1)/2^32 per start and direction, ~700 starts: ~1 %
    assert valid <= 6


def test_flat_profile_is_no_tape():
    assert ref.detect(np.full(512, 30000, dtype=np.uint16))["status"] == "no_tape"


@pytest.mark.parametrize("bad", [
    [], np.zeros(0), np.zeros(127), np.zeros(4097), np.zeros((16, 64)),
    np.array(["a"] * 200), np.zeros(200, dtype=bool), np.zeros(200, dtype=complex),
    np.array([1.0, np.nan] * 100), [[1, 2], [3]], None, "12 13 14",
])
def test_bad_input(bad):
    r = ref.detect(bad)
    assert r["status"] == "bad_input" and r["valid"] is False
    assert r["position_um"] is None and r["bit_index"] is None


def test_len_check_too_short():
    with pytest.raises(ValueError):
        ref.detect(np.zeros(256), len_check=10)


def marker_profile(ident, ppb, first_u, reverse=False, n=1024, count=100, start=None):
    """count bits of a family-7 marker from s[start], on white, from sensor first_u.

    By default start is chosen so that the sequence bits just before and just
    after the printed piece are 1: the white margins (0) then break the parity
    at once and the run ends exactly at the printed bars.
    """
    seq = Sequence(7, ident=ident)
    full = np.tile(seq.full(), 3)
    if start is None:
        start = next(k for k in range(1, 127) if full[127 + k - 1] and full[127 + k + count])
    bits = full[127 + start:127 + start + count]
    if reverse:  # the printed piece's first bit is at sensor first_u + count*ppb, running left
        coord = count - (n / 2 - first_u) / ppb
    else:
        coord = (n / 2 - first_u) / ppb
    return render(bits, 0, coord, ppb, n, reverse), seq, start


@pytest.mark.parametrize("ident,ppb,first_u", [(0, 4.0, 150), (5, 5.3, 200), (11, 3.1, 300),
                                               (17, 7.2, 100)])
def test_marker_found_with_extent(ident, ppb, first_u):
    count = 100
    p, seq, start = marker_profile(ident, ppb, first_u, count=count)
    hits = ref.detect_markers(p, families=((7, None),), len_check=27)
    assert len(hits) == 1, hits
    h = hits[0]
    assert (h["id"], h["degree"], h["poly"], h["direction"]) == (ident, 7, seq.poly, "forward")
    assert abs(h["ppb"] - ppb) < 0.02 * ppb
    assert h["length"] == count and h["start_index"] == start
    last_u = first_u + count * ppb
    assert abs(h["first_sample"] - first_u) <= 2
    assert abs(h["last_sample"] + 1 - last_u) <= 2
    assert h["reverse_alias"] == id_of_poly(reciprocal(seq.poly, 7), 7)


def test_marker_extent_grows_over_consistent_margin():
    # s[0..6] = 1000000 is preceded by zeros in the sequence itself: the white
    # margin before it reads as those zeros, so the run starts up to 5 bits early.
    ppb, first_u = 4.0, 150
    p, seq, _ = marker_profile(0, ppb, first_u, count=127, start=0)
    (h,) = ref.detect_markers(p, families=((7, 0),))
    assert 0 < (first_u - h["first_sample"]) / ppb <= 6
    assert h["start_index"] == (-round((first_u - h["first_sample"]) / ppb)) % 127


def test_marker_reverse_and_single_id():
    p, seq, start = marker_profile(3, 4.5, 250, reverse=True, count=100)
    hits = ref.detect_markers(p, families=((7, 3),), len_check=27)
    assert len(hits) == 1
    h = hits[0]
    assert h["id"] == 3 and h["direction"] == "reverse"
    assert h["length"] == 100 and h["start_index"] == start
    assert abs(h["first_sample"] - 250) <= 2
    assert abs(h["last_sample"] + 1 - (250 + 100 * 4.5)) <= 2
    # the same profile with the polynomial given as a word, and with other families
    assert ref.detect_markers(p, families=((7, seq.poly),))[0]["id"] == 3
    assert ref.detect_markers(p, families=((8, None), (9, None), (10, None))) == []


def test_marker_noise_and_bad_input():
    rng = np.random.default_rng(5)
    false = sum(bool(ref.detect_markers(rng.integers(0, 65536, 1024), families=((7, None),)))
                for _ in range(100))
    assert false <= 5  # bound 18 * 127 / 2^27 per start and direction
    assert ref.detect_markers(np.zeros(50)) == []
