"""host/plim/trajectory.py: the motion envelope of docs/conventions.md section 8.3
over every scenario and many seeds, dirt fixed on the tape, the truth of
foreign stretches, gaps and kidnaps, the frame times, reproducibility, and
the judging of readings."""

import io
import math

import numpy as np
import pytest

from plim import render as rd
from plim import trajectory as tj

ENV = tj.MOTION_ENVELOPE
SEEDS = range(8)
FRAMES = 300
IN_ENVELOPE = [s for s in tj.SCENARIOS if s != "overspeed"]


@pytest.fixture(scope="module")
def drawn():
    """Every scenario, SEEDS, FRAMES frames: (trajectory, truth of every frame)."""
    out = {}
    for s in tj.SCENARIOS:
        for seed in SEEDS:
            tr = tj.make(s, seed, FRAMES)
            out[s, seed] = (tr, [tr.truth(j) for j in range(tr.frames)])
    return out


def dense(tr, step_s=None):
    """The motion sampled finely over the trajectory's time."""
    t_end = tr.mid_s()[-1]
    step = step_s or min(1e-4, 0.05 / tr.rate_hz)
    t = np.arange(0.0, t_end, step)
    return t, tr.motion.at(t)


# ---------------------------------------------------------------- envelope


@pytest.mark.parametrize("scenario", IN_ENVELOPE)
def test_motion_within_the_envelope(drawn, scenario):
    for seed in SEEDS:
        tr, truth = drawn[scenario, seed]
        x, v, a = tr.kinematics()
        assert np.abs(v).max() <= ENV["speed_mm_s"] + 1e-6, (seed, np.abs(v).max())
        assert np.abs(tr.motion.a).max() <= ENV["accel_mm_s2"] + 1e-9
        # and within the limits it was planned with
        assert np.abs(tr.motion.v0).max() <= tr.v_max_mm_s * (1 + 1e-9)
        assert np.abs(tr.motion.a).max() <= tr.a_max_mm_s2 * (1 + 1e-9)
        # independent of the segments: finite differences of the position
        t, (xd, vd, _ad) = dense(tr)
        h = t[1] - t[0]
        jumps = np.zeros(len(t) - 1, dtype=bool)
        for k in tr.kidnaps:          # a kidnap's discontinuity (inside its lift)
            s = k - 1
            while s > 0 and tr.lifted[s - 1]:
                s -= 1
            jumps |= (t[1:] >= tr.mid_s()[s] - h) & (t[:-1] <= tr.mid_s()[k - 1] + h)
        speed = np.abs(np.diff(xd)) / h
        assert speed[~jumps].max() <= ENV["speed_mm_s"] * (1 + 1e-6) + 1e-6
        acc = np.abs(np.diff(xd, 2)) / h ** 2
        ok = ~(jumps[1:] | jumps[:-1])
        assert acc[ok].max() <= ENV["accel_mm_s2"] * (1 + 1e-3) + 1e-3, (seed, acc[ok].max())
        # frame rate, exposure, motion blur
        assert 25.0 <= tr.rate_hz <= 2000.0
        period_us = 1e6 / tr.rate_hz
        assert 1 <= tr.exposure_us <= min(tj.MAX_EXPOSURE_US, 0.9 * period_us)
        mb = np.array([r["motion_bits"] for r in truth])
        assert mb.max() <= ENV["motion_bits"] + 1e-12
        assert np.allclose(mb, np.abs(v) * tr.exposure_us * 1e-6 / tr.pitch_mm)
        assert not any(r["labels"]["overspeed"] for r in truth)


@pytest.mark.parametrize("scenario", tj.SCENARIOS)
def test_frames_and_views(drawn, scenario):
    for seed in SEEDS:
        tr, truth = drawn[scenario, seed]
        t = np.array([r["t_us"] for r in truth])
        assert t.dtype.kind == "i" and len(t) == FRAMES
        dt = np.diff(t)
        assert (dt > 0).all()                       # times never decrease (and here grow)
        period_us = 1e6 / tr.rate_hz
        assert dt.min() >= math.floor(period_us)
        assert dt.max() <= ENV["frame_gap_s"] * 1e6 + 1
        missed = np.array([r["missed"] for r in truth])
        # a frame after k missed ones comes k + 1 periods after the one before
        assert np.all(np.abs(dt - (missed[1:] + 1) * period_us) <= 1.0)
        if scenario != "drops":
            assert not missed.any()
        for r in truth:
            assert r["bits_in_view"] >= ENV["bits_in_view"]
            lo, hi = r["view_bits"]
            assert hi - lo >= 0.98 * r["bits_in_view"]
            sc = rd.Scene.from_json(r["scene"])
            view = sc.n / sc.ppb
            # dirt of docs/conventions.md section 4 in every view
            seen = [(c, w) for c, w, _v in sc.dirt
                    if r["tape_bits"] + c + w / 2 > lo and r["tape_bits"] + c - w / 2 < hi]
            assert len(seen) <= 2
            assert sum(w for _c, w in seen) <= 0.15 * view + 1e-9
            assert all(0.0 < w <= 3.0 for _c, w in seen)


def test_the_scenarios_do_what_they_say(drawn):
    def all_of(s):
        return [drawn[s, seed] for seed in SEEDS]

    rates = {s: [tr.rate_hz for tr, _ in all_of(s)] for s in tj.SCENARIOS}
    assert rates["slow_rate"] == [25.0] * len(SEEDS)
    assert rates["fast_rate"] == [2000.0] * len(SEEDS)
    assert min(min(r) for r in rates.values()) == 25.0
    fast_v = [np.abs(tr.kinematics()[1]).max() for tr, _ in all_of("fast")]
    assert min(fast_v) > 8000.0                  # near 10 m/s
    fast_a = [np.abs(tr.motion.a).max() for tr, _ in all_of("fast")]
    assert min(fast_a) > 13000.0                 # near 20 m/s^2
    # reversals: the speed changes sign while the acceleration is at full
    for tr, _ in all_of("fast"):
        t, (_x, v, a) = dense(tr, 1e-4)
        flips = np.nonzero(np.sign(v[1:]) * np.sign(v[:-1]) < 0)[0]
        if len(flips):
            assert np.abs(a[flips]).min() > 13000.0
    # every fault appears
    assert all(tr.joints and tr.lifted.any() for tr, _ in all_of("gap"))
    assert all(tr.kidnaps for tr, _ in all_of("kidnap"))
    assert all(tr.foreign for tr, _ in all_of("foreign"))
    drops = [(tr.missed == 1).sum() for tr, _ in all_of("drops")]
    stalls = [(tr.missed >= 2).sum() for tr, _ in all_of("drops")]
    assert min(drops) >= 1 and min(stalls) >= 1
    for tr, truth in all_of("drops"):
        dts = [r["dt_us"] for r in truth if r["labels"]["stall"]]
        assert max(dts) <= 200_000
    # dirty: the full density of docs/conventions.md section 4 on average
    per_view = []
    for tr, truth in all_of("dirty"):
        per_view += [len(rd.Scene.from_json(r["scene"]).dirt) for r in truth]
    assert 1.0 < np.mean(per_view) <= 2.0
    # overspeed: above 10 m/s, never at rest; labelled where it is
    for tr, truth in all_of("overspeed"):
        v = np.abs(tr.kinematics()[1])
        assert v.max() > ENV["speed_mm_s"]
        for r, vv in zip(truth, v):
            assert r["labels"]["overspeed"] == (vv > ENV["speed_mm_s"]
                                                or r["motion_bits"] > ENV["motion_bits"])
        assert np.abs(tr.motion.a).max() <= ENV["accel_mm_s2"] + 1e-9


# ---------------------------------------------------------------- the tape's features


def test_dirt_stays_fixed_on_the_tape(drawn):
    """The same tape coordinate is darkened in consecutive frames: the pixels
    that see a dark blob's tape interval are dark in both frames, at other
    pixel indices as the tape moves."""
    checked = 0
    for seed in SEEDS:
        tr, truth = drawn["dirty", seed]
        for j in range(tr.frames - 1):
            a, b = truth[j], truth[j + 1]
            if a["labels"]["lifted"] or b["labels"]["lifted"]:
                continue
            sa, sb = rd.Scene.from_json(a["scene"]), rd.Scene.from_json(b["scene"])
            moved_px = abs(b["tape_bits"] - a["tape_bits"]) * sa.ppb
            if not 3.0 < moved_px < sa.n / 4:
                continue
            # blobs as tape coordinates
            ta = {round(c + a["tape_bits"], 6): (w, v) for c, w, v in sa.dirt}
            tb = {round(c + b["tape_bits"], 6): (w, v) for c, w, v in sb.dirt}
            for c in set(ta) & set(tb):
                w, v = ta[c]
                if w < 1.5 or v > 0.3:
                    continue
                idx = []
                for sc in (sa, sb):
                    u = np.arange(sc.n, dtype=np.float64)
                    t0 = rd.tape_coordinate(sc, u)
                    t1 = rd.tape_coordinate(sc, u + 1)
                    lo, hi = np.minimum(t0, t1), np.maximum(t0, t1)
                    m = 0.5 * sc.motion_bits + 0.1 + 4 * sc.blur_px / sc.ppb + 0.2
                    inside = (lo > c - w / 2 + m) & (hi < c + w / 2 - m)
                    if not inside.any():
                        break
                    clean = rd.render_clean(sc)
                    light = rd.illumination(sc, u + 0.5)
                    assert np.abs(clean[inside] - v * light[inside]).max() < 0.02 * light.max()
                    idx.append(np.nonzero(inside)[0])
                if len(idx) == 2:
                    assert idx[0][0] != idx[1][0]
                    checked += 1
    assert checked >= 10


def test_dirt_is_in_tape_coordinates_frame_after_frame(drawn):
    for s in ("dirty", "smooth", "kidnap"):
        for seed in SEEDS:
            tr, truth = drawn[s, seed]
            tape = {round(float(c), 6) for c in tr.dirt[:, 0]}
            for r in truth:
                sc = rd.Scene.from_json(r["scene"])
                for c, _w, _v in sc.dirt:
                    assert round(c + r["tape_bits"], 6) in tape


def test_foreign_stretches_truth_and_rendering(drawn):
    inside = straddle = 0
    for seed in SEEDS:
        tr, truth = drawn["foreign", seed]
        for r in truth:
            p = r["tape_bits"]
            lo, hi = r["view_bits"]
            acc = r["acceptable_bits"]
            holds = [(a, b, s) for a, b, s in tr.foreign if b > lo and a < hi]
            own = any(not any(a <= x < b for a, b, _ in holds)
                      for x in np.linspace(lo, hi, 2001))
            want = ([p] if own else []) + [(p + s) % tr.period for _a, _b, s in holds]
            assert acc == pytest.approx(want, abs=1e-9)
            assert r["labels"]["foreign"] == bool(holds)
            assert r["labels"]["both"] == (len(want) >= 2)
            ref_in = [s for a, b, s in holds if a <= p < b]
            assert r["position_bits"] == pytest.approx((p + ref_in[0]) % tr.period if ref_in
                                                       else p)
            if holds and not own:
                # the whole view in the stretch: it shows the other coordinate's code
                (a, b, s), = holds
                sc = rd.Scene.from_json(r["scene"])
                there = rd.Scene.from_json({**r["scene"], "position_bits": p + s,
                                            "foreign": []})
                d = rd.render_clean(sc) - rd.render_clean(there)
                assert np.abs(d[8:-8]).max() < 1e-9     # (the ends: blur from beyond)
                inside += 1
            elif len(want) == 2:
                straddle += 1
    assert inside >= 20 and straddle >= 20


def test_a_gap_shows_no_tape(drawn):
    lifted = joint = 0
    for seed in SEEDS:
        tr, truth = drawn["gap", seed]
        for r in truth:
            sc = rd.Scene.from_json(r["scene"])
            lo, hi = r["view_bits"]
            if r["labels"]["lifted"]:
                assert r["acceptable_bits"] == [] and r["labels"]["blank_view"]
                clean = rd.render_clean(sc)
                light = rd.illumination(sc, np.arange(sc.n) + 0.5)
                refl = clean / light
                assert np.abs(refl - refl.mean()).max() < 1e-3
                lifted += 1
                continue
            for a, b, value in tr.joints:
                assert 0 < (b - a) * tr.pitch_mm <= ENV["blank_mm"]
                if a <= lo and hi <= b:        # the whole view over a joint
                    assert r["acceptable_bits"] == []
                    joint += 1
                elif b > lo and a < hi:
                    assert r["labels"]["joint"]
                    # no dirt where there is no tape
                    for c, w, _v in sc.dirt:
                        p = r["tape_bits"]
                        assert not (p + c + w / 2 > a and p + c - w / 2 < b)
        # a lift lasts at most 50 mm of travel
        x = tr.kinematics()[0]
        runs = np.flatnonzero(np.diff(np.concatenate([[0], tr.lifted.astype(int), [0]])))
        for s, e in zip(runs[::2], runs[1::2]):
            assert np.ptp(x[s:e]) <= ENV["blank_mm"] + 1e-9
    assert lifted > 50


def test_kidnaps(drawn):
    for seed in SEEDS:
        tr, truth = drawn["kidnap", seed]
        x = tr.kinematics()[0]
        for k in tr.kidnaps:
            s = k - 1
            while s > 0 and tr.lifted[s - 1]:
                s -= 1
            assert tr.lifted[s:k].all() and not tr.lifted[k] and k - s >= 2
            assert abs(x[k] - x[s - 1]) >= 100.0            # moved elsewhere
            assert truth[k]["labels"]["kidnap"]
            assert all(truth[j]["acceptable_bits"] == [] for j in range(s, k))
            assert truth[k]["acceptable_bits"] == [pytest.approx(x[k] / tr.pitch_mm)]
        assert sum(r["labels"]["kidnap"] for r in truth) == len(tr.kidnaps)


# ---------------------------------------------------------------- files and seeds


def text_of(tr):
    f, g = io.StringIO(), io.StringIO()
    tr.write(f, g)
    return f.getvalue(), g.getvalue()


def test_same_seed_same_file_other_seed_other_file():
    a = text_of(tj.make("drops", 4, 60))
    b = text_of(tj.make("drops", 4, 60))
    c = text_of(tj.make("drops", 5, 60))
    d = text_of(tj.make("smooth", 4, 60))
    assert a == b
    assert a[0] != c[0] and a[0] != d[0]


def test_text_form(drawn):
    tr = tj.make("kidnap", 2, 60)
    text, truth = text_of(tr)
    lines = text.splitlines()
    assert lines[0].startswith("# trajectory kidnap, seed 2: 60 frames")
    import json
    recs = [json.loads(s) for s in truth.splitlines()]
    assert len(lines) == 61 and len(recs) == 60
    for k, (line, rec) in enumerate(zip(lines[1:], recs)):
        head, *samples = line.split(" ")
        assert head == f"t={rec['t_us']}" and rec["line"] == k + 2 and rec["frame"] == k
        sc = rd.Scene.from_json(rec["scene"])
        prof = rd.render_profile(sc, np.random.default_rng(rec["noise_seed"]))
        assert samples == [str(v) for v in prof.tolist()]
        assert set(rec["labels"]) == set(tj.LABELS)


def test_bad_requests():
    with pytest.raises(ValueError, match="scenario"):
        tj.make("sideways", 1, 100)
    for n in (0, tj.MIN_FRAMES - 1):
        with pytest.raises(ValueError, match="frames must be an integer >= 50"):
            tj.make("smooth", 1, n)
    for s in tj.SCENARIOS:                  # the fewest frames: every scenario draws
        assert tj.make(s, 1, tj.MIN_FRAMES).frames == tj.MIN_FRAMES
    with pytest.raises(ValueError, match="dirt"):
        tj.make("smooth", 1, 100, dirt=())
    with pytest.raises(ValueError, match="too short"):
        tj.make("fast", 1, 100, degree=7, poly=0x83)


def test_scene_overrides_fix_the_sensor():
    tr = tj.make("smooth", 3, 60, ppb=5.0, n=640, cnr=float("inf"))
    assert (tr.base.ppb, tr.base.n, tr.base.cnr) == (5.0, 640, float("inf"))
    tr = tj.make("smooth", 3, 60, nominal=True)
    assert tr.base.n == rd.Scene().n and tr.base.ppb == rd.Scene().ppb


# ---------------------------------------------------------------- judging


def test_wrong_readings():
    per = 65535
    assert not tj.is_wrong(False, None, [100.0], per)             # not valid: never wrong
    assert not tj.is_wrong(False, None, [], per)
    assert tj.is_wrong(True, 100.0, [], per)                      # valid with no tape in view
    assert not tj.is_wrong(True, 100.5, [100.0], per)             # the tolerance, inclusive
    assert tj.is_wrong(True, 100.51, [100.0], per)
    assert not tj.is_wrong(True, 5100.2, [100.0, 5100.0], per)    # either code's
    assert tj.is_wrong(True, 2600.0, [100.0, 5100.0], per)
    assert not tj.is_wrong(True, 0.2, [per - 0.1], per)           # around the period
    assert tj.error_bits(0.2, [per - 0.1], per) == pytest.approx(0.3)
    assert tj.error_bits(99.0, [100.0, 98.5], per) == pytest.approx(0.5)
    assert tj.error_bits(1.0, [], per) is None
    assert tj.WRONG_BITS == 0.5
