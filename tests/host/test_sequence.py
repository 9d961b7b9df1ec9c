"""host/plim/sequence.py: conventions, enumeration, jump-ahead, lookup."""

import random

import numpy as np
import pytest

from plim import sequence as sq

TEST_VECTORS = {  # docs/conventions.md section 1
    (7, 0): (0x83, "1000000111111101010100110011"),
    (16, 0): (0x1002D, "100000000000000010111101000010110101101000011111"),
}


def bits_str(a):
    return "".join(map(str, a))


@pytest.mark.parametrize("key", sorted(TEST_VECTORS))
def test_conventions_vectors(key):
    degree, ident = key
    poly, vec = TEST_VECTORS[key]
    assert sq.poly_for_id(degree, ident) == poly
    assert bits_str(sq.Sequence(degree, ident=ident).window(0, len(vec))) == vec


@pytest.mark.parametrize("degree,count", [(7, 18), (8, 16), (9, 48), (10, 60), (16, 2048)])
def test_family_counts(degree, count):
    assert sq.family_size(degree) == count
    polys = sq.primitive_polys(degree)
    assert len(polys) == count
    assert np.all(np.diff(polys.astype(np.int64)) > 0), "IDs must be in ascending order"


def brute_period(degree, poly):
    """Period of the recurrence of docs/conventions.md section 1 by stepping from the start state."""
    a = [(poly >> (degree - j)) & 1 for j in range(degree)]
    state = [1] + [0] * (degree - 1)
    start = list(state)
    for t in range(1, 1 << degree):
        new = 0
        for j in range(degree):
            new ^= a[j] & state[j]
        state = state[1:] + [new]
        if state == start:
            return t
    return None


@pytest.mark.parametrize("degree", [7, 8])
def test_enumeration_is_exactly_the_maximal_period_polys(degree):
    """Every odd candidate: in the list exactly when its period is 2^M-1."""
    listed = set(int(p) for p in sq.primitive_polys(degree))
    for poly in range((1 << degree) + 1, 2 << degree, 2):
        full = brute_period(degree, poly) == (1 << degree) - 1
        assert (poly in listed) == full, hex(poly)
        assert sq.is_primitive(poly, degree) == full


def test_report_table1_polynomials():
    """The 18 IDs of the report's Table 1 (its polynomial column is exact)."""
    table1 = ["10000011", "10001001", "10001111", "10010001", "10011101", "10100111",
              "10101011", "10111001", "10111111", "11000001", "11001011", "11010011",
              "11010101", "11100101", "11101111", "11110001", "11110111", "11111101"]
    assert [sq.poly_binary(int(p), 7) for p in sq.primitive_polys(7)] == table1


@pytest.mark.parametrize("degree", range(sq.MIN_DEGREE, sq.MAX_DEGREE + 1))
def test_locate_inverts_state_both_directions(degree):
    seq = sq.Sequence(degree)
    rnd = random.Random(degree)
    for _ in range(25):
        k = rnd.randrange(seq.period)
        assert seq.locate(seq.state(k)) == k
        back = [seq.bit((k - j) % seq.period) for j in range(degree)]
        assert seq.locate(back, reverse=True) == k


def test_window_wraps_and_agrees_with_bit():
    seq = sq.Sequence(9, ident=5)
    w = seq.window(seq.period - 10, 30)
    assert list(w) == [seq.bit((seq.period - 10 + j) % seq.period) for j in range(30)]


def test_every_window_of_family_8_locates():
    for ident in range(sq.family_size(8)):
        seq = sq.Sequence(8, ident=ident)
        full = seq.full()
        ext = np.concatenate([full, full[:8]])
        for k in range(seq.period):
            assert seq.locate(list(ext[k:k + 8])) == k


def test_reciprocal_and_binary():
    assert sq.reciprocal(0x83, 7) == 0xC1
    assert sq.poly_binary(0x1002D, 16) == "10000000000101101"


@pytest.mark.parametrize("call,match", [
    (lambda: sq.check_degree(6), r"degree must be in 7\.\.24 \(got 6\)"),
    (lambda: sq.check_degree(25), r"degree must be in 7\.\.24"),
    (lambda: sq.poly_for_id(7, 18), r"ID must be in 0\.\.17 for degree 7"),
    (lambda: sq.poly_for_id(16, -1), r"ID must be in 0\.\.2047"),
    (lambda: sq.Sequence(16, poly=0x10001), r"not a primitive polynomial"),
    (lambda: sq.Sequence(7).bit(127), r"bit index must be in 0\.\.126"),
    (lambda: sq.Sequence(7).window(0, -1), r"count must be 0 or more"),
    (lambda: sq.Sequence(7).locate(0), r"nonzero 7-bit"),
    (lambda: sq.Sequence(7).locate([1, 0]), r"7 bits"),
])
def test_bad_requests_name_the_range(call, match):
    with pytest.raises(sq.SequenceError, match=match):
        call()
