"""Python model and C core (through build/lib/libplim.so) agree on every family."""

import random

import pytest

from plim import native
from plim import sequence as sq


@pytest.fixture(scope="module")
def lib():
    return native.Library()


@pytest.mark.parametrize("degree", range(sq.MIN_DEGREE, sq.MAX_DEGREE + 1))
def test_shipped_polys_and_sizes(lib, degree):
    assert lib.family_size(degree) == sq.family_size(degree)
    shipped = lib.shipped_ids(degree)
    full = degree in (7, 8, 9, 10, 16)
    assert shipped == (sq.family_size(degree) if full else 1)
    polys = sq.primitive_polys(degree) if full else [sq.poly_for_id(degree, 0)]
    assert [lib.poly(degree, i) for i in range(shipped)] == [int(p) for p in polys]


def _ids(degree):
    if degree in (7, 8, 9, 10):
        return range(sq.family_size(degree))
    if degree == 16:
        return range(0, 2048, 37)
    return [0]


@pytest.mark.parametrize("degree", range(sq.MIN_DEGREE, sq.MAX_DEGREE + 1))
def test_bits_states_and_lookup_agree(lib, degree):
    rnd = random.Random(1000 + degree)
    for ident in _ids(degree):
        py = sq.Sequence(degree, ident=ident)
        c = lib.sequence(degree, ident=ident)
        for _ in range(8):
            k = rnd.randrange(py.period)
            assert c.window(k, 70) == list(py.window(k, 70))
            st = py.state(k)
            assert c.state(k) == st
            assert c.locate(st) == k == py.locate(st)
            rev = int(format(c.state((k - degree + 1) % py.period), f"0{degree}b"), 2)
            assert c.locate(rev, reverse=True) == py.locate(rev, reverse=True)
            assert c.locate(st, dlog=True) == k


def test_c_errors_are_named(lib):
    with pytest.raises(native.NativeError, match="degree outside 7..24"):
        lib.poly(30, 0)
    with pytest.raises(native.NativeError, match="ID outside the family"):
        lib.poly(7, 18)
    c = lib.sequence(16)
    with pytest.raises(native.NativeError, match="window not in any m-sequence"):
        c.locate(0)
    with pytest.raises(native.NativeError, match="bit index outside the period"):
        c.bit(65535)
