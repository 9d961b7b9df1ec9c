"""host/plim/frames.py: 2-D frames, their ground truth, files, trajectories."""

import dataclasses
import json
import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from plim import frames as fr  # noqa: E402
from plim import render  # noqa: E402

POS_TOL_BITS = 0.05


@pytest.fixture(scope="module")
def det():
    native = pytest.importorskip("plim.native")
    try:
        lib = native.Library()
    except native.LibraryError as e:
        pytest.skip(str(e))
    return native.Detector(lib, degree=16, ident=0, pitch_um=1000)


def scene(**kw):
    base = dict(ppb=6.0, position_bits=30000.25, black=0.1, level=0.5)
    base.update(kw)
    return render.Scene(**base)


# ---------------------------------------------------------------- geometry


@pytest.mark.parametrize("kw,tol", [
    (dict(), 1e-12),
    (dict(ppb=4.3, position_bits=12345.6, tilt=0.015, distortion=-0.01, motion_bits=0.3,
          spread_bits=0.1, dirt=((3.0, 2.0, 0.1),), black=0.2, level=0.6, gradient=0.2,
          reverse=True), 1e-6),
    (dict(ppb=4.3, blur_px=1.2, tilt=-0.02, distortion=0.02, gradient=-0.2), 1e-3),
])
def test_rows_inside_the_band_are_the_1d_model(kw, tol):
    """Angle 0, lateral 0: every row well inside the band is the line profile
    of plim.render with N = W (same geometry, same exact pixel integration)."""
    sc = scene(**kw)
    fs = fr.FrameScene(scene=sc, width=640, height=64, band_px=30)
    img = fr.render_clean(fs)
    ref = render.render_clean(dataclasses.replace(sc, n=640))
    for y in range(32 - 10, 32 + 10):
        assert np.abs(img[y] - ref).max() < tol, y
    # outside the band: the background under the illumination
    assert np.allclose(img[0], fs.background * render.illumination(
        dataclasses.replace(sc, n=640), np.arange(640) + 0.5), atol=2e-3)


def test_truth_fields_and_foot():
    sc = scene(reverse=True)
    fs = fr.FrameScene(scene=sc, width=800, height=100, lateral_px=12.0, angle_deg=2.0)
    t = fs.truth()
    assert t["position_mm"] == pytest.approx(30000.25)
    assert t["direction"] == "reverse" and t["ppb"] == 6.0
    assert t["lateral_px"] == 12.0 and t["angle_deg"] == 2.0
    assert t["reference_px"] == [400.0, 50.0]
    fx, fy = t["foot_px"]
    th = math.radians(2.0)
    # F - C is perpendicular to the tape axis and |F - C| = lateral
    assert (fx - 400) * math.cos(th) + (fy - 50) * math.sin(th) == pytest.approx(0, abs=1e-12)
    assert math.hypot(fx - 400, fy - 50) == pytest.approx(12.0)
    assert fr.tape_coordinate(fs, fx, fy) == pytest.approx(sc.position_bits, abs=1e-9)
    # one pixel along the axis from the foot: one pixel of tape (reverse: backwards)
    assert fr.tape_coordinate(fs, fx + math.cos(th), fy + math.sin(th)) == pytest.approx(
        sc.position_bits - 1 / 6.0, abs=1e-6)
    assert t["id"] == 0 and t["degree"] == 16 and t["pitch_mm"] == 1.0
    back = fr.FrameScene.from_json(json.loads(json.dumps(fs.to_json())))
    assert back.truth() == t


def _along_centre_line(frame, fs, n, offsets):
    """A profile sampled along the tape's centre line through the foot
    (bilinear), summed over lines parallel to it."""
    f = frame.astype(np.float32)
    fx, fy = fs.foot()
    (ax, ay), (nx, ny) = fs.axis()
    s = np.arange(n) + 0.5 - n / 2.0
    tot = np.zeros(n)
    for o in offsets:
        mx = (fx + s * ax + o * nx - 0.5).astype(np.float32)[None, :]
        my = (fy + s * ay + o * ny - 0.5).astype(np.float32)[None, :]
        tot += cv2.remap(f, mx, my, cv2.INTER_LINEAR)[0]
    return np.rint(tot * (0.9 * 65535 / tot.max())).astype(np.uint16)


@pytest.mark.parametrize("reverse", [False, True])
def test_rotated_offset_frame_follows_the_perpendicular_foot_rule(det, reverse):
    """Angle 2 deg, lateral 15 px: read along the tape's centre line, the
    detector finds the truth at the foot; read along image rows through the
    band (a plain band sum) it is off by lateral * tan(angle) pixels, which
    shows where the truth is not."""
    ppb, lat, ang = 6.0, 15.0, 2.0
    sc = scene(ppb=ppb, blur_px=0.8, cnr=200, reverse=reverse)
    fs = fr.FrameScene(scene=sc, width=1280, height=128, band_px=40, lateral_px=lat,
                       angle_deg=ang)
    frame = fr.render_frame(fs, np.random.default_rng(3))
    r = det.run(_along_centre_line(frame, fs, 1024, np.arange(-12, 13)))
    assert r["valid"]
    assert abs(r["position_bits"] - sc.position_bits) < POS_TOL_BITS
    rows = fr.band_rows(frame)
    drift = 1280 / 6 * math.tan(math.radians(ang))     # over the middle third of x
    assert 64 + lat - 20 - drift - 1 < rows[0] < rows[1] < 64 + lat + 20 + drift + 1
    r = det.run(fr.profile_from_frame(frame, rows))
    shift = lat * math.tan(math.radians(ang)) / ppb * (-1 if reverse else 1)
    assert r["valid"]
    assert abs(r["position_bits"] - (sc.position_bits + shift)) < 0.02
    assert abs(r["position_bits"] - sc.position_bits) > POS_TOL_BITS


def test_band_sum_reads_the_truth_at_angle_0_lateral_10(det):
    sc = scene(ppb=5.0, blur_px=0.8, motion_bits=0.2, cnr=30, gradient=0.1,
               vignetting=-0.1, position_bits=4567.8, depth=8)
    fs = fr.FrameScene(scene=sc, lateral_px=10.0, angle_deg=0.0,
                       spots=((8.0, 5.0, 2.0, 12.0, 0.1),),
                       scratches=((100.0, 5.0, 500.0, 90.0, 0.6, 1.2),))
    frame = fr.render_frame(fs, np.random.default_rng(5))
    assert frame.dtype == np.uint8 and frame.shape == (96, 1280)
    lo, hi = fr.band_rows(frame)
    assert 48 + 10 - 20 <= lo < hi <= 48 + 10 + 20
    prof = fr.profile_from_frame(frame)
    assert prof.dtype == np.uint16 and len(prof) == 1280
    assert int(prof.max()) <= (hi - lo) * 255
    r = det.run(prof)
    assert r["valid"] and r["direction"] == "forward"
    assert abs(r["position_bits"] - fs.truth()["position_bits"]) < POS_TOL_BITS


def test_profile_from_frame_rows_and_scaling():
    a = np.full((10, 16), 60000, dtype=np.uint16)
    p = fr.profile_from_frame(a, (2, 6))
    assert p.dtype == np.uint16 and np.all(p == round(4 * 60000 * 65535 / (4 * 65535)))
    b = np.full((10, 16), 200, dtype=np.uint8)
    assert np.all(fr.profile_from_frame(b, slice(0, 10)) == 2000)
    assert np.all(fr.profile_from_frame(b, [1, 3, 5]) == 600)
    with pytest.raises(ValueError):
        fr.profile_from_frame(b, (4, 4))


def test_depth_is_msb_aligned_and_noise_level():
    sc = scene(depth=12, cnr=20.0)
    fs = fr.FrameScene(scene=sc, width=256, height=16, band_px=40)
    f = fr.render_frame(fs, np.random.default_rng(1))
    assert f.dtype == np.uint16 and np.all(f % 16 == 0)
    clean = fr.render_clean(fs)
    resid = f / 65520.0 - clean
    assert resid.std() == pytest.approx(render.noise_sigma(sc), rel=0.1)


def test_validation():
    with pytest.raises(ValueError, match="angle"):
        fr.FrameScene(angle_deg=60).validate()
    with pytest.raises(ValueError, match="band_px"):
        fr.FrameScene(band_px=0).validate()
    with pytest.raises(ValueError, match="ppb"):
        fr.FrameScene(scene=render.Scene(ppb=-1)).validate()


def test_perspective_is_the_pinhole_camera():
    f, d, phi, w = 1500.0, 80.0, 10.0, 1280
    ppb, tilt = fr.perspective(phi, d, f, 1.0, w)
    # brute force: X(u) = D tan(phi + atan(u / f)), local ppb = 1 / X'(u)
    ph = math.radians(phi)

    def X(u):
        return d * math.tan(ph + math.atan(u / f))
    h = 1e-3
    local = lambda u: 2 * h / (X(u + h) - X(u - h))  # noqa: E731
    assert local(0.0) == pytest.approx(ppb, rel=1e-6)
    assert local(w / 2.0) / local(0.0) - 1.0 == pytest.approx(tilt, rel=1e-5)
    assert tilt < 0                     # the right end is farther away
    assert fr.perspective(0.0, d, f, 1.0, w) == (pytest.approx(f / d), 0.0)


# ---------------------------------------------------------------- files


@pytest.mark.parametrize("dtype,ext", [(np.uint8, ".pgm"), (np.uint16, ".pgm"),
                                       (np.uint8, ".png"), (np.uint16, ".png")])
def test_frame_file_round_trip(tmp_path, dtype, ext):
    rng = np.random.default_rng(2)
    top = np.iinfo(dtype).max
    a = rng.integers(0, top + 1, size=(24, 40)).astype(dtype)
    p = fr.write_frame(tmp_path / f"f{ext}", a)
    back = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert back.dtype == dtype and np.array_equal(back, a)
    mine, maxval = fr.read_frame(p)
    assert np.array_equal(mine, a) and maxval == top
    if ext == ".pgm":
        data = p.read_bytes()
        assert data.startswith(b"P5")
        assert len(data) >= a.size * np.dtype(dtype).itemsize


def test_rendered_frame_written_and_read(tmp_path):
    fs = fr.sample_frame(np.random.default_rng(4), width=320, height=48, band_px=20)
    f = fr.render_frame(fs, np.random.default_rng(5))
    p = fr.write_frame(tmp_path / "x.pgm", f)
    fr.write_truth(tmp_path / "x.json", fs.truth())
    g, _ = fr.read_frame(p)
    assert np.array_equal(f, g)
    t = json.loads((tmp_path / "x.json").read_text())
    assert t["position_mm"] == pytest.approx(fs.scene.position_bits)
    assert abs(t["angle_deg"]) <= 3.0


# ---------------------------------------------------------------- trajectories


def _check_kinematics(pts, v_max, accel, fps):
    t = np.array([p.t_s for p in pts])
    x = np.array([p.position_mm for p in pts])
    v = np.array([p.velocity_mm_s for p in pts])
    assert np.allclose(np.diff(t), 1.0 / fps)
    assert np.all(np.abs(v) <= v_max + 1e-9)
    # mean speed between frames within the limits, and consistent with v
    dv = np.diff(x) * fps
    assert np.all(np.abs(dv) <= v_max + 1e-9)
    assert np.all(np.abs(np.diff(v)) * fps <= accel + 1e-6)
    return t, x, v


def test_trapezoid_trajectory():
    pts = fr.trajectory("trapezoid", length_mm=100.0, v_max_mm_s=50.0, accel=200.0, fps=50.0,
                        start_mm=1000.0)
    t, x, v = _check_kinematics(pts, 50.0, 200.0, 50.0)
    assert x[0] == 1000.0 and v[0] == 0.0
    assert x[-1] == pytest.approx(1100.0) and v[-1] == 0.0
    assert np.all(np.diff(x) >= -1e-12)
    assert v.max() == pytest.approx(50.0)
    # duration: two ramps of v/a = 0.25 s + cruise (100 - v^2/a) / v = 1.75 s
    moving = t[v > 0]
    assert 2.25 - 0.03 < moving[-1] < 2.25
    # the speed profile: accelerate, cruise, decelerate
    assert [p.accel_mm_s2 for p in pts[1:5]] == [200.0] * 4
    assert fr.motion_bits(50.0, 0.002, 0.5) == pytest.approx(0.2)


def test_short_move_is_a_triangle_and_backwards():
    pts = fr.trajectory("trapezoid", length_mm=-4.0, v_max_mm_s=50.0, accel=200.0, fps=200.0,
                        start_mm=500.0, dwell_s=0.05)
    t, x, v = _check_kinematics(pts, 50.0, 200.0, 200.0)
    peak = math.sqrt(200.0 * 4.0)          # reached at half way
    assert np.abs(v).max() <= peak + 1e-9 and np.abs(v).max() > 0.95 * peak
    assert np.all(v <= 0) and x[-1] == pytest.approx(496.0)
    assert np.all(x[t <= 0.05] == 500.0)     # the dwell


def test_constant_and_sine_trajectories():
    pts = fr.trajectory("constant", length_mm=30.0, v_max_mm_s=20.0, fps=10.0)
    assert all(p.velocity_mm_s == 20.0 for p in pts)
    assert pts[-1].position_mm == pytest.approx(1030.0)
    pts = fr.trajectory("sine", length_mm=10.0, v_max_mm_s=5.0, fps=100.0, start_mm=0.0)
    t, x, v = _check_kinematics(pts, 5.0, 1e9, 100.0)
    assert x.max() == pytest.approx(10.0, abs=1e-3) and x[-1] == pytest.approx(0.0, abs=1e-6)
    assert np.abs(v).max() == pytest.approx(5.0, rel=1e-3)
    with pytest.raises(ValueError):
        fr.trajectory("zigzag")
    with pytest.raises(ValueError):
        fr.trajectory(v_max_mm_s=0)
