"""The C detector (build/lib/libplim.so) against the renderer's ground truth.

Speed and the envelope-wide accuracy goals are benchmarks (make bench);
these tests pin down behaviour that must always hold.
"""

import numpy as np
import pytest

from plim import native, render, sequence


@pytest.fixture(scope="module")
def det():
    return native.Detector(native.Library())


def err_bits(r, scene):
    e = r["position_bits"] - scene.position_bits
    return (e + 32767.5) % 65535 - 32767.5


@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("ppb", [2.5, 3.7, 6.0, 9.3, 12.0])
def test_clean_views_read_to_a_thousandth_of_a_bit(det, ppb, reverse):
    rng = np.random.default_rng(int(ppb * 10) + reverse)
    for _ in range(5):
        sc = render.Scene(n=1024, ppb=ppb, position_bits=float(rng.uniform(100, 65400)),
                          reverse=reverse)
        r = det.run(render.render_profile(sc, rng))
        assert r["valid"], r
        assert abs(err_bits(r, sc)) < 0.002
        assert r["direction"] == ("reverse" if reverse else "forward")
        assert r["bit_index"] == int(np.floor(sc.position_bits))
        assert abs(r["ppb"] / ppb - 1) < 0.005


def test_envelope_sample_never_wrong(det):
    """60 random envelope cases: every valid reading within half a bit."""
    rng = np.random.default_rng(20261214)
    valid = 0
    for _ in range(60):
        sc = render.sample_scene(rng)
        r = det.run(render.render_profile(sc, rng))
        if r["valid"]:
            valid += 1
            assert abs(err_bits(r, sc)) < 0.5, (sc, r)
            assert 0.0 <= r["quality"] <= 1.0
    assert valid >= 45  # availability is a benchmark; this only catches collapse


@pytest.mark.parametrize("kind", render.DISTRACTOR_KINDS)
def test_not_tape_is_never_valid(det, kind):
    rng = np.random.default_rng(len(kind))
    for n in (128, 700, 4096):
        for _ in range(10):
            r = det.run(render.render_distractor(kind, rng, n))
            assert not r["valid"], (kind, n, r)


def test_other_ids_of_family_16_are_not_read(det):
    rng = np.random.default_rng(5)
    polys = sequence.primitive_polys(16)
    for ident in (1, 2, 100, 1000, 2047):
        sc = render.Scene(n=1024, ppb=5.1, position_bits=20000.5, poly=int(polys[ident]))
        r = det.run(render.render_profile(sc, rng))
        assert not r["valid"], (ident, r)


def test_other_sequence_configured(det):
    lib = native.Library()
    d7 = native.Detector(lib, degree=7, ident=11, min_bits=28)
    rng = np.random.default_rng(9)
    sc = render.Scene(n=512, ppb=4.3, position_bits=60.25, degree=7,
                      poly=int(sequence.primitive_polys(7)[11]))
    r = d7.run(render.render_profile(sc, rng))
    assert r["valid"], r
    assert abs(err_bits(r, sc)) < 0.01
