"""host/plim/render.py: exact geometry, pixel integration, blur, noise, envelope."""

import json
import math

import numpy as np
import pytest

from plim import render as rd
from plim.sequence import Sequence

SEQ = Sequence(16, poly=0x1002D)
FULL = 65535

# Isolated edges of the default tape (8 equal bits on either side):
RISE = 61481   # bit 61480 = 0 (white), bit 61481 = 1 (black)
FALL = 28386   # bit 28385 = 1 (black), bit 28386 = 0 (white)


def phi_integral(z):
    """Antiderivative of the standard normal CDF."""
    return z * 0.5 * (1 + math.erf(z / math.sqrt(2))) + math.exp(-z * z / 2) / math.sqrt(2 * math.pi)


def hand_profile(sc):
    """Pixel means of the (spread) reflectance for a scene without tilt,
    distortion, blur or motion: an independent, loop-by-loop computation."""
    assert sc.tilt == 0 and sc.distortion == 0 and sc.blur_px == 0 and sc.motion_bits == 0
    n, p, e = sc.n, sc.position_bits, sc.spread_bits
    k0 = int(math.floor(p - n / 2 / sc.ppb)) - 3
    bits = SEQ.window(k0, int(n / sc.ppb) + 8)
    runs, k = [], 0
    while k < len(bits):
        if bits[k]:
            j = k
            while j < len(bits) and bits[j]:
                j += 1
            runs.append((k0 + k - e, k0 + j + e))
            k = j
        else:
            k += 1
    out = []
    for i in range(n):
        a = p + (i - n / 2) / sc.ppb
        b = p + (i + 1 - n / 2) / sc.ppb
        if sc.reverse:
            a, b = 2 * p - b, 2 * p - a
        blk = sum(max(0.0, min(b, r1) - max(a, r0)) for r0, r1 in runs) / (b - a)
        out.append(sc.level * (blk * sc.black + (1 - blk)))
    return np.array(out)


def test_isolated_edges_are_where_the_tests_assume():
    assert list(SEQ.window(RISE - 8, 16)) == [0] * 8 + [1] * 8
    assert list(SEQ.window(FALL - 8, 16)) == [1] * 8 + [0] * 8


# ---------------------------------------------------------------- geometry

@pytest.mark.parametrize("reverse", [False, True])
@pytest.mark.parametrize("n", [128, 1000, 4096, 777])
def test_reference_point_is_position_exactly(reverse, n):
    sc = rd.Scene(n=n, ppb=3.7, position_bits=12345.678, reverse=reverse,
                  tilt=0.02, distortion=-0.02)
    assert rd.tape_coordinate(sc, np.array([n / 2]))[0] == sc.position_bits
    # and tape coordinate grows with u forward, falls in reverse
    t = rd.tape_coordinate(sc, np.array([0.0, n / 2, float(n)]))
    assert (np.diff(t) > 0).all() != reverse


def test_mapping_scale_and_direction():
    sc = rd.Scene(n=1000, ppb=5.0, position_bits=100.0)
    t = rd.tape_coordinate(sc, np.array([0.0, 1000.0]))
    assert t == pytest.approx([0.0, 200.0], abs=1e-12)
    sc.reverse = True
    t = rd.tape_coordinate(sc, np.array([0.0, 1000.0]))
    assert t == pytest.approx([200.0, 0.0], abs=1e-12)


def local_ppb(sc, u, h=1e-3):
    t = rd.tape_coordinate(sc, np.array([u - h, u + h]))
    return 2 * h / abs(t[1] - t[0])


@pytest.mark.parametrize("tilt", [-0.02, -0.005, 0.01, 0.02])
@pytest.mark.parametrize("reverse", [False, True])
def test_tilt_scale_at_the_ends(tilt, reverse):
    sc = rd.Scene(n=2048, ppb=7.0, tilt=tilt, reverse=reverse)
    assert local_ppb(sc, 1024.0) == pytest.approx(7.0, rel=1e-8)
    assert local_ppb(sc, 2048.0) == pytest.approx(7.0 * (1 + tilt), rel=1e-7)
    assert local_ppb(sc, 0.0) == pytest.approx(7.0 * (1 - tilt), abs=7.0 * 2 * tilt ** 2 + 1e-7)


@pytest.mark.parametrize("kappa", [-0.02, 0.013, 0.02])
def test_distortion_displacement_at_the_ends(kappa):
    sc = rd.Scene(n=1000, ppb=4.0, position_bits=5000.0, distortion=kappa)
    t = rd.tape_coordinate(sc, np.array([0.0, 1000.0]))
    # x = +-500 (1 + kappa) pixels from the centre, 4 px per bit
    assert t == pytest.approx([5000 - 125 * (1 + kappa), 5000 + 125 * (1 + kappa)], abs=1e-9)
    assert local_ppb(sc, 500.0) == pytest.approx(4.0, rel=1e-8)
    # radial: cubic in the distance from the centre
    t = rd.tape_coordinate(sc, np.array([250.0, 750.0]))
    assert t == pytest.approx([5000 - 62.5 * (1 + kappa / 4), 5000 + 62.5 * (1 + kappa / 4)], abs=1e-9)


def test_truth():
    sc = rd.Scene(n=2000, ppb=8.0, position_bits=4321.75, reverse=True, pitch_mm=1.5)
    t = sc.truth()
    assert t["position_mm"] == pytest.approx(4321.75 * 1.5)
    assert t["position_bits"] == 4321.75
    assert t["bit_index"] == 4321
    assert t["direction"] == "reverse"
    assert t["ppb"] == 8.0
    assert t["bits_in_view"] == pytest.approx(250.0)
    assert rd.Scene().truth()["direction"] == "forward"


# ---------------------------------------------------------------- pixel values

def test_hand_computed_pixels_at_an_edge():
    # edge white->black at T=61481 lands at u = 64 - 0.1*4 = 63.6
    sc = rd.Scene(n=128, ppb=4.0, position_bits=RISE + 0.1, level=0.6, black=0.2)
    clean = rd.render_clean(sc)
    # (tolerance: 61481.1 itself is only good to 7e-12 in a double)
    assert clean[62] == pytest.approx(0.6, abs=1e-10)          # white
    assert clean[63] == pytest.approx(0.6 * (0.6 * 1 + 0.4 * 0.2), abs=1e-10)  # 0.6 px white
    assert clean[64] == pytest.approx(0.12, abs=1e-10)         # black
    prof = rd.render_profile(sc)
    assert prof.dtype == np.uint16 and prof.shape == (128,)
    assert (prof[62], prof[63], prof[64]) == (39321, 26738, 7864)
    # whole profile: every pixel is exactly white, black or the straddle mix
    assert np.abs(clean - hand_profile(sc)).max() < 1e-10


@pytest.mark.parametrize("ppb,pos,reverse", [
    (4.3, 30000.37, False), (3.1, 1234.9, True), (7.7, 50.5, False),
    (2.5, 65000.01, True), (12.0, 777.777, False)])
def test_exact_integration_against_hand(ppb, pos, reverse):
    sc = rd.Scene(n=256, ppb=ppb, position_bits=pos, reverse=reverse, level=0.7, black=0.3)
    assert np.abs(rd.render_clean(sc) - hand_profile(sc)).max() < 1e-11


@pytest.mark.parametrize("e", [-0.15, -0.07, 0.05, 0.15])
def test_ink_spread_moves_edges(e):
    # rising edge (white->black) moves left by e, falling edge right by e
    # pixel 63 covers T in [edge-0.2, edge+0.2] (2.5 px per bit)
    sc = rd.Scene(n=128, ppb=2.5, position_bits=RISE + 0.2, level=1.0, black=0.0, spread_bits=e)
    c = rd.render_clean(sc)
    assert c[63] == pytest.approx(1 - (0.2 + e) / 0.4, abs=1e-10)   # black from RISE-e
    assert c[62] == 1.0 and c[64] == 0.0
    sc = rd.Scene(n=128, ppb=2.5, position_bits=FALL + 0.2, level=1.0, black=0.0, spread_bits=e)
    c = rd.render_clean(sc)
    assert c[63] == pytest.approx(1 - (0.2 + e) / 0.4, abs=1e-10)   # black up to FALL+e
    assert c[62] == 0.0 and c[64] == 1.0
    # and everywhere, against the run-by-run hand computation
    for rev in (False, True):
        sc = rd.Scene(n=300, ppb=3.3, position_bits=4444.4, reverse=rev, spread_bits=e)
        assert np.abs(rd.render_clean(sc) - hand_profile(sc)).max() < 1e-11


def test_reverse_mirrors():
    kw = dict(n=500, ppb=4.4, position_bits=2222.2, distortion=0.02, blur_px=0.9,
              motion_bits=0.3, vignetting=-0.1, spread_bits=0.08,
              dirt=((3.0, 2.0, 0.1), (-20.0, 1.5, 1.1)))
    fwd = rd.render_clean(rd.Scene(**kw))
    rev = rd.render_clean(rd.Scene(reverse=True, **kw))
    assert np.abs(rev[::-1] - fwd).max() < 1e-12
    pf = rd.render_profile(rd.Scene(**kw)).astype(int)
    pr = rd.render_profile(rd.Scene(reverse=True, **kw)).astype(int)
    assert np.abs(pr[::-1] - pf).max() <= 1
    # and it is not symmetric by accident
    assert np.abs(fwd[::-1] - fwd).max() > 0.1


@pytest.mark.parametrize("value", [0.0, 0.25, 1.1])
@pytest.mark.parametrize("reverse", [False, True])
def test_dirt(value, reverse):
    kw = dict(n=400, ppb=5.0, position_bits=20000.0, reverse=reverse, level=0.5, black=0.2)
    plain = rd.render_clean(rd.Scene(**kw))
    dirty = rd.render_clean(rd.Scene(dirt=((4.0, 3.0, value),), **kw))
    t0 = rd.tape_coordinate(rd.Scene(**kw), np.arange(400.0))     # pixel start
    t1 = rd.tape_coordinate(rd.Scene(**kw), np.arange(400.0) + 1)  # pixel end
    lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
    # blob over [20002.5, 20005.5), soft edges 0.2 bit wide
    eps = 1e-9
    inside = (lo >= 20002.6 - eps) & (hi <= 20005.4 + eps)
    outside = (hi <= 20002.4 + eps) | (lo >= 20005.6 - eps)
    assert inside.sum() == 14 and outside.sum() == 400 - 16   # 0.2 bit = 1 px
    assert np.abs(dirty[inside] - 0.5 * value).max() < 1e-12
    assert np.array_equal(dirty[outside], plain[outside])
    # the edges are ramps: every pixel between lies between the two values
    edge = ~(inside | outside)
    assert np.all(dirty[edge] >= np.minimum(plain[edge], 0.5 * value) - 1e-12)
    assert np.all(dirty[edge] <= np.maximum(plain[edge], 0.5 * value) + 1e-12)


# ---------------------------------------------------------------- blur

def flat_ends(**kw):
    """A scene whose ends are covered by white dirt: flat beyond +-20 bits."""
    return rd.Scene(n=512, ppb=6.0, position_bits=40000.3,
                    dirt=((-40.0, 40.0, 1.0), (40.0, 40.0, 1.0)), **kw)


@pytest.mark.parametrize("blur,motion", [(1.5, 0.0), (0.0, 0.5), (0.7, 0.23), (0.2, 0.01)])
def test_blur_conserves_integrated_reflectance(blur, motion):
    sharp = rd.render_clean(flat_ends())
    soft = rd.render_clean(flat_ends(blur_px=blur, motion_bits=motion))
    assert np.abs(sharp[:20] - 0.5).max() < 1e-12 and np.abs(sharp[-20:] - 0.5).max() < 1e-12
    assert soft.sum() == pytest.approx(sharp.sum(), rel=1e-12)
    assert np.abs(soft - sharp).max() > 1e-3      # it did blur


@pytest.mark.parametrize("m", [0.05, 0.37, 0.5])
def test_motion_blur_is_the_mean_over_the_exposure(m):
    base = dict(n=256, ppb=4.3, reverse=True, spread_bits=0.1)
    p0 = 30000.37
    blurred = rd.render_clean(rd.Scene(position_bits=p0, motion_bits=m,
                                       dirt=((2.0, 1.0, 0.2),), **base))
    k = 400
    shots = []
    for i in range(k):
        dp = m * ((i + 0.5) / k - 0.5)
        # the dirt travels with the tape (its centre is given relative to the position)
        shots.append(rd.render_clean(rd.Scene(position_bits=p0 + dp,
                                              dirt=((2.0 - dp, 1.0, 0.2),), **base)))
    assert np.abs(blurred - np.mean(shots, axis=0)).max() < 2e-6


@pytest.mark.parametrize("sigma", [0.1, 0.3, 0.8, 1.5])
@pytest.mark.parametrize("frac", [0.0, 0.3, 0.77])
def test_optical_blur_of_an_edge_is_gaussian_in_pixels(sigma, frac):
    sc = rd.Scene(n=128, ppb=5.0, position_bits=RISE + frac, blur_px=sigma, black=0.2, level=0.6)
    c = rd.render_clean(sc)
    ue = 64 - frac * 5
    want = np.array([0.6 * (1 - 0.8 * sigma * (phi_integral((i + 1 - ue) / sigma)
                                              - phi_integral((i - ue) / sigma)))
                     for i in range(40, 88)])
    err = c[40:88] - want
    # shape within 2e-3 of the contrast; the edge's location (its mass) exact
    assert np.abs(err).max() < 2e-3 * 0.48
    assert abs(err.sum()) < 1e-10     # (61481.3 is good to ~4e-12 in a double)


# ---------------------------------------------------------------- illumination, noise

def flat_white(**kw):
    return rd.Scene(dirt=((0.0, 4000.0, 1.0),), **kw)


def test_illumination_profile():
    sc = flat_white(n=1024, ppb=4.0, level=0.7, gradient=-0.25, vignetting=-0.15)
    c = rd.render_clean(sc)

    def i_of(u):
        r = (u - 512) / 512
        return 0.7 * (1 - 0.25 * (u / 1024 - 0.5)) * (1 - 0.15 * r * r)

    u = np.arange(1024.0)
    want = (i_of(u) + 4 * i_of(u + 0.5) + i_of(u + 1)) / 6   # Simpson: exact for a cubic
    assert np.abs(c - want).max() < 1e-7
    assert c[0] == pytest.approx(0.7 * 1.125 * 0.85, rel=1e-3)
    assert c[-1] == pytest.approx(0.7 * 0.875 * 0.85, rel=1e-3)


@pytest.mark.parametrize("depth,rows,cnr", [(16, 1, 50.0), (16, 1, 10.0), (12, 4, 30.0),
                                            (8, 16, 20.0), (10, 64, 100.0)])
def test_noise_sigma_matches_cnr(depth, rows, cnr):
    sc = flat_white(n=4096, ppb=8.0, level=0.5, black=0.1, cnr=cnr, depth=depth, rows=rows)
    prof = rd.render_profile(sc, np.random.default_rng(7)).astype(float)
    unit = rows * ((1 << depth) - 1)   # full scale of the summed profile
    assert prof.mean() / unit == pytest.approx(0.5, rel=0.01)
    sigma = prof.std() / unit
    assert sigma == pytest.approx(0.5 * 0.9 / cnr, rel=0.05)


def test_noiseless_is_noiseless():
    sc = flat_white(n=512, level=0.6)
    assert np.unique(rd.render_profile(sc, np.random.default_rng(1))).size == 1


# ---------------------------------------------------------------- depth, rows

@pytest.mark.parametrize("depth,rows", [(8, 1), (8, 257), (10, 64), (12, 16), (16, 1), (9, 3)])
def test_depth_and_rows_range(depth, rows):
    top = rows * ((1 << depth) - 1)
    dirt = ((-10.0, 4.0, 1.5), (10.0, 4.0, 0.0))
    sc = rd.Scene(n=256, depth=depth, rows=rows, level=0.9, dirt=dirt)
    prof = rd.render_profile(sc)
    assert prof.dtype == np.uint16
    assert prof.max() == top     # saturated under the bright dirt
    assert prof.min() == 0       # black dirt
    sc = rd.Scene(n=256, depth=depth, rows=rows, level=0.9, cnr=10.0, dirt=dirt)
    prof = rd.render_profile(sc, np.random.default_rng(3)).astype(int)
    assert prof.max() <= top and prof.min() >= 0
    if rows == 1:                # clipped per row, not after the sum
        assert prof.max() == top and prof.min() == 0
    sc = rd.Scene(n=256, depth=depth, rows=rows, level=0.6)
    prof = rd.render_profile(sc)
    assert prof.max() == round(0.6 * ((1 << depth) - 1)) * rows
    assert np.all(prof % rows == 0)   # noiseless: rows identical, each quantised


@pytest.mark.parametrize("depth,rows", [(8, 258), (10, 65), (12, 17), (16, 2)])
def test_too_many_rows_is_an_error(depth, rows):
    with pytest.raises(ValueError, match=r"rows.*depth|depth.*rows"):
        rd.render_profile(rd.Scene(n=128, depth=depth, rows=rows))


@pytest.mark.parametrize("field,value", [("depth", 7), ("depth", 17), ("rows", 0),
                                         ("spread_bits", 0.5), ("ppb", 0.0), ("n", 4)])
def test_bad_fields_are_errors(field, value):
    with pytest.raises(ValueError, match=field):
        rd.render_profile(rd.Scene(**{field: value}))


# ---------------------------------------------------------------- scenes over the envelope

def test_sample_scene_respects_the_envelope():
    rng = np.random.default_rng(2024)
    env = rd.ENVELOPE
    per = SEQ.period
    seen = {"reverse": set(), "depth": set(), "blobs": set(), "rows>1": False,
            "dark": False, "bright": False}
    cnrs, ns = [], []

    def inside(name, v):
        lo, hi = env[name]
        assert lo <= v <= hi, (name, v)

    for _ in range(500):
        sc = rd.sample_scene(rng)
        assert isinstance(sc.n, int)
        for name in ("n", "ppb", "tilt", "distortion", "blur_px", "motion_bits", "level",
                     "gradient", "vignetting", "black", "spread_bits", "cnr", "depth", "rows"):
            inside(name, getattr(sc, name))
        view = sc.n / sc.ppb
        inside("bits_in_view", view)
        inside("blur_bits", sc.blur_px / sc.ppb)
        assert 10 <= sc.cnr <= 1000
        assert sc.depth in (8, 10, 12, 16)
        assert sc.rows * ((1 << sc.depth) - 1) <= 65535
        assert sc.rows <= 16 and (sc.depth != 16 or sc.rows == 1)
        inside("dirt_blobs", len(sc.dirt))
        widths = [w for _, w, _ in sc.dirt]
        for c, w, v in sc.dirt:
            inside("dirt_width_bits", w)
            assert abs(c) <= view / 2
            assert 0 <= v <= 0.3 or 0.9 <= v <= 1.1
            seen["dark" if v <= 0.3 else "bright"] = True
        inside("dirt_fraction", sum(widths) / view)
        ends = rd.tape_coordinate(sc, np.array([-5.0, sc.n + 5.0]))
        assert ends.min() >= 2 and ends.max() <= per - 2
        assert sc.degree == 16 and sc.poly == 0x1002D and sc.pitch_mm == 1.0
        seen["reverse"].add(sc.reverse)
        seen["depth"].add(sc.depth)
        seen["blobs"].add(len(sc.dirt))
        seen["rows>1"] |= sc.rows > 1
        cnrs.append(sc.cnr)
        ns.append(sc.n)
    # it covers the envelope, not a corner of it
    assert seen["reverse"] == {False, True}
    assert seen["depth"] == {8, 10, 12, 16}
    assert seen["blobs"] == {0, 1, 2}
    assert seen["rows>1"] and seen["dark"] and seen["bright"]
    assert min(cnrs) < 15 and max(cnrs) > 600
    assert min(ns) < 160 and max(ns) > 3000
    assert 0.4 < np.mean(np.array(ns) < 724) < 0.6        # log-uniform: median ~ sqrt(128*4096)


def test_sample_scene_small_views_and_short_families():
    rng = np.random.default_rng(77)
    fracs = []
    for _ in range(2000):
        sc = rd.sample_scene(rng, n=128, ppb=4.0)   # 32 bits in view: the dirt limit binds
        view = sc.n / sc.ppb
        fracs.append(sum(w for _, w, _ in sc.dirt) / view)
        assert all(abs(c) <= view / 2 and w <= 3 for c, w, _ in sc.dirt)
    assert max(fracs) <= 0.15 + 1e-12
    assert max(fracs) > 0.149
    for degree, poly in ((7, 0x83), (10, 0x409)):
        per = (1 << degree) - 1
        for _ in range(300):
            sc = rd.sample_scene(rng, degree=degree, poly=poly)
            assert 128 <= sc.n <= 4096 and 2.5 <= sc.ppb <= 12 and sc.n / sc.ppb >= 32
            ends = rd.tape_coordinate(sc, np.array([-5.0, sc.n + 5.0]))
            assert ends.min() >= 2 and ends.max() <= per - 2, (sc, ends)


def test_sample_scene_overrides():
    rng = np.random.default_rng(5)
    for _ in range(50):
        sc = rd.sample_scene(rng, cnr=float("inf"), dirt=(), n=256, depth=8)
        assert math.isinf(sc.cnr) and sc.dirt == () and sc.n == 256 and sc.depth == 8
        assert 2.5 <= sc.ppb <= 8.0               # drawn with the overridden n
    sc = rd.sample_scene(rng, degree=10, poly=0x409, pitch_mm=2.0)
    assert (sc.degree, sc.poly, sc.pitch_mm) == (10, 0x409, 2.0)
    ends = rd.tape_coordinate(sc, np.array([0.0, float(sc.n)]))
    assert ends.min() >= 0 and ends.max() <= 1023
    with pytest.raises(TypeError):
        rd.sample_scene(rng, nosuchfield=1)


def test_sampled_scenes_render():
    rng = np.random.default_rng(11)
    for _ in range(30):
        sc = rd.sample_scene(rng)
        prof = rd.render_profile(sc, rng)
        assert prof.dtype == np.uint16 and prof.shape == (sc.n,)
        assert prof.max() <= sc.rows * ((1 << sc.depth) - 1)


def test_json_round_trip():
    rng = np.random.default_rng(9)
    for _ in range(20):
        sc = rd.sample_scene(rng)
        text = json.dumps(sc.to_json(), allow_nan=False)
        assert rd.Scene.from_json(json.loads(text)) == sc
    sc = rd.Scene(dirt=((1.0, 2.0, 0.1),))
    d = json.loads(json.dumps(sc.to_json(), allow_nan=False))
    assert d["cnr"] is None and d["dirt"] == [[1.0, 2.0, 0.1]]
    assert rd.Scene.from_json(d) == sc
    with pytest.raises(ValueError):
        rd.Scene.from_json({"bogus": 1})


def test_reproducible():
    sc = rd.sample_scene(np.random.default_rng(1), cnr=20.0)
    a = rd.render_profile(sc, np.random.default_rng(42))
    b = rd.render_profile(sc, np.random.default_rng(42))
    c = rd.render_profile(sc, np.random.default_rng(43))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert rd.sample_scene(np.random.default_rng(8)) == rd.sample_scene(np.random.default_rng(8))


# ---------------------------------------------------------------- distractors

@pytest.mark.parametrize("kind", rd.DISTRACTOR_KINDS)
@pytest.mark.parametrize("n", [128, 1000, 4096])
def test_distractors(kind, n):
    a = rd.render_distractor(kind, np.random.default_rng(n), n)
    b = rd.render_distractor(kind, np.random.default_rng(n), n)
    assert a.dtype == np.uint16 and a.shape == (n,)
    assert np.array_equal(a, b)
    assert a.std() > 0


def test_distractor_kinds():
    assert set(rd.DISTRACTOR_KINDS) == {"noise", "photo", "grating", "barcode", "flat"}
    with pytest.raises(ValueError, match="kind"):
        rd.render_distractor("tape", np.random.default_rng(0), 100)


# ---------------------------------------------------------------- stretches (trajectories)

@pytest.mark.parametrize("shift", [1234.0, -77.37, 40000.5, 3.0])
@pytest.mark.parametrize("reverse", [False, True])
def test_a_foreign_stretch_prints_the_code_of_another_coordinate(shift, reverse):
    kw = dict(n=512, ppb=4.3, blur_px=0.8, motion_bits=0.3, spread_bits=0.07, tilt=0.01,
              distortion=-0.01, reverse=reverse, dirt=((5.0, 2.0, 0.1),))
    whole = rd.render_clean(rd.Scene(position_bits=20000.2, foreign=((-1e4, 1e4, shift),), **kw))
    there = rd.render_clean(rd.Scene(position_bits=20000.2 + shift, **kw))
    assert np.abs(whole - there).max() < 1e-9
    # a stretch over part of the view: that code inside, the tape's own outside
    sc = rd.Scene(position_bits=20000.2, foreign=((-10.0, 15.0, shift),), **kw)
    part = rd.render_clean(sc)
    own = rd.render_clean(rd.Scene(position_bits=20000.2, **kw))
    t0 = rd.tape_coordinate(sc, np.arange(512.0)) - 20000.2
    t1 = rd.tape_coordinate(sc, np.arange(512.0) + 1) - 20000.2
    lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
    reach = 2.0     # blur (0.8 px < 0.2 bit, 4 sigma) and motion (0.15) beyond an edge
    inside = (lo > -10.0 + reach) & (hi < 15.0 - reach)
    outside = (hi < -10.0 - reach) | (lo > 15.0 + reach)
    assert inside.sum() > 80 and outside.sum() > 300
    assert np.abs(part[inside] - there[inside]).max() < 1e-9
    assert np.abs(part[outside] - own[outside]).max() < 1e-9
    assert np.abs(part[inside] - own[inside]).max() > 0.1


@pytest.mark.parametrize("reverse", [False, True])
def test_a_blank_stretch_shows_no_tape(reverse):
    kw = dict(n=400, ppb=5.0, level=0.5, black=0.2, reverse=reverse, blur_px=0.5)
    sc = rd.Scene(position_bits=30000.0, blank=((-1e4, 1e4, 0.4),), **kw)
    flat = rd.render_clean(sc)
    assert np.abs(flat - 0.4 * 0.5).max() < 1e-12
    sc = rd.Scene(position_bits=30000.0, blank=((-5.0, 20.0, 0.6),), **kw)
    c = rd.render_clean(sc)
    own = rd.render_clean(rd.Scene(position_bits=30000.0, **kw))
    t = rd.tape_coordinate(sc, np.arange(400.0) + 0.5) - 30000.0
    inside = (t > -5.0 + 1.0) & (t < 20.0 - 1.0)
    assert inside.sum() > 100
    assert np.abs(c[inside] - 0.3).max() < 1e-12
    outside = (t < -6.0) | (t > 21.0)
    assert np.array_equal(c[outside], own[outside])


def test_stretches_round_trip_and_checks():
    sc = rd.Scene(blank=((1.0, 5.0, 0.3),), foreign=((-4.0, 2.0, 999.5),))
    d = json.loads(json.dumps(sc.to_json(), allow_nan=False))
    assert d["blank"] == [[1.0, 5.0, 0.3]] and d["foreign"] == [[-4.0, 2.0, 999.5]]
    assert rd.Scene.from_json(d) == sc
    for bad in (dict(blank=((5.0, 1.0, 0.3),)), dict(foreign=((0.0, 2.0),)),
                dict(foreign=((0.0, float("inf"), 3.0),))):
        name = next(iter(bad))
        with pytest.raises(ValueError, match=name):
            rd.render_clean(rd.Scene(**bad))
