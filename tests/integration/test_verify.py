"""plim verify and plim render, in-process, against the real C detector."""

import argparse
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cv2")
pytest.importorskip("matplotlib")

from plim import cmd_render, cmd_verify, frames, native, render, verify  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
LIB = ROOT / "build" / "lib" / "libplim.so"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

pytestmark = pytest.mark.skipif(not LIB.exists(), reason="run make firmware first")


def parser():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    cmd_verify.register(sub)
    cmd_render.register(sub)
    return ap


def run(argv):
    args = parser().parse_args(argv)
    out = io.StringIO()
    rc = args.func(args, out)
    return rc, out.getvalue()


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    d = tmp_path_factory.mktemp("verify")
    rc, text = run(["verify", "--quick", "--out", str(d)])
    return rc, text, d, json.loads((d / "summary.json").read_text())


@pytest.fixture(scope="module")
def det():
    return native.Detector(native.Library(), degree=16, ident=0, pitch_um=1000)


# ---------------------------------------------------------------- sweeps


def test_report_summary_and_plots_exist(quick):
    rc, text, d, s = quick
    report = (d / "report.md").read_text()
    assert report.startswith("# plim verify")
    assert (d / "cases.json").is_file()
    pngs = sorted(d.glob("*.png"))
    names = {p.name for p in pngs}
    assert {"error_vs_position.png", "availability_map.png"} <= names
    assert {f"cond_{c.name}.png" for c in verify.CONDITIONS} <= names
    for p in pngs:
        assert p.read_bytes()[:8] == PNG_MAGIC
        assert f"]({p.name})" in report
    assert set(s["plots"].values()) <= names
    for name in ("position", "envelope", "map", "ppb", "blur", "noise", "tilt",
                 "distortion", "contrast", "dirt"):
        assert s["sets"][name]["cases"] > 0


def test_exit_status_says_whether_the_goals_hold(quick):
    rc, text, d, s = quick
    failed = [g for g in s["goals"] if not g["ok"]]
    assert rc == (1 if failed else 0)
    assert s["ok"] == (not failed)
    for g in failed:
        assert f"goal failed: {g['goal']} on {g['scope']}" in text
    if not failed:
        assert "all goals hold" in text
    o = s["overall"]
    assert {g["goal"]: g["ok"] for g in s["goals"] if g["scope"] == "all"} == {
        "wrong readings = 0": o["wrong"] == 0,
        "valid >= 99 %": o["valid_pct"] >= 99.0,
        "RMS <= 0.01 bit": o["rms_bits"] <= 0.01,
        "p99 <= 0.04 bit": o["p99_bits"] <= 0.04,
    }


def test_summary_figures_match_a_direct_run(quick, det):
    """The position set (all of it) and every 4th envelope case, rendered
    again from their keys and read by the detector directly."""
    rc, text, d, s = quick
    cases = json.loads((d / "cases.json").read_text())
    seed = cases["seed"]
    for name, step in (("position", 1), ("envelope", 4)):
        pc = cases["per_case"][name]
        valid, err = [], []
        for k in range(0, len(pc["index"]), step):
            spec = verify.CaseSpec(name, pc["index"][k], verify._nan(pc["x"][k]),
                                   verify._nan(pc["y"][k]))
            scene, prof = verify.make_case(seed, spec)
            r = det.run(prof)
            assert r["valid"] == pc["valid"][k]
            assert r["status"] == pc["status"][k]
            if r["valid"]:
                e = verify.wrap_error(r["position_bits"], scene.position_bits)
                assert e == pytest.approx(pc["error_bits"][k], abs=1e-5)
            valid.append(r["valid"])
            err.append(verify.wrap_error(r["position_bits"], scene.position_bits)
                       if r["valid"] else math.nan)
        mine = verify.summary(np.array(valid), np.array(err))
        if step == 1:
            for key in ("cases", "valid", "wrong", "rms_bits", "p99_bits", "max_bits"):
                assert mine[key] == pytest.approx(s["sets"][name][key], abs=1e-5), key
    # the stored per-case readings give the summary's figures
    for name, pc in cases["per_case"].items():
        v = np.array(pc["valid"])
        e = np.array([math.nan if x is None else x for x in pc["error_bits"]])
        mine = verify.summary(v, e)
        for key in ("cases", "valid", "wrong", "rms_bits", "p99_bits"):
            assert mine[key] == pytest.approx(s["sets"][name][key], abs=1e-5), (name, key)
    # the availability map is the map set's availability per cell
    pc = cases["per_case"]["map"]
    x, y, v = np.array(pc["x"]), np.array(pc["y"]), np.array(pc["valid"])
    for i, p in enumerate(s["map"]["ppb"]):
        for j, q in enumerate(s["map"]["cnr"]):
            sel = (x == p) & (y == q)
            assert 100.0 * v[sel].mean() == pytest.approx(s["map"]["valid_pct"][i][j])


def test_bad_verify_options_raise_the_error_class(tmp_path):
    for argv in (["verify", "--jobs", "0", "--out", str(tmp_path)],
                 ["verify", "--scale", "-1", "--out", str(tmp_path)],
                 ["verify", "--images", str(tmp_path / "nowhere"), "--out", str(tmp_path)],
                 ["verify", "--images", str(tmp_path), "--out", str(tmp_path / "o")]):
        with pytest.raises(cmd_verify.VerifyError):
            run(argv)
    assert issubclass(cmd_verify.VerifyError, ValueError)


# ---------------------------------------------------------------- images


def test_images_of_known_position(tmp_path):
    img = tmp_path / "img"
    rc, text = run(["render", "--frames", "-o", str(img), "--nominal", "--count", "1",
                    "--position-mm", "12345.678", "--ppb", "5", "--blur-px", "0.8",
                    "--cnr", "40", "--lateral-px", "7", "--depth", "8"])
    assert rc == 0 and (img / "frame_0000.pgm").is_file()
    for k, (pos, ppb, lat, depth, ext) in enumerate([(2222.2, 4.0, -9.0, 16, "png"),
                                                     (40001.9, 7.5, 12.0, 12, "pgm"),
                                                     (63000.05, 3.2, 0.0, 8, "png")]):
        sc = render.Scene(ppb=ppb, position_bits=pos, blur_px=0.6, cnr=40, motion_bits=0.1,
                          black=0.2, level=0.6, gradient=0.1, depth=depth, reverse=k == 1)
        fs = frames.FrameScene(scene=sc, lateral_px=lat)
        f = frames.render_frame(fs, np.random.default_rng(k))
        frames.write_frame(img / f"x{k}.{ext}", f)
        frames.write_truth(img / f"x{k}.json", fs.truth())
    frames.write_frame(img / "no_sidecar.png", f)
    out = tmp_path / "rep"
    rc, text = run(["verify", "--images", str(img), "--out", str(out), "--format", "html"])
    s = json.loads((out / "summary.json").read_text())
    assert (out / "report.html").read_text().startswith("<!DOCTYPE html>")
    assert (out / "images_error.png").read_bytes()[:8] == PNG_MAGIC
    assert s["cases"] == 4 and s["skipped_no_sidecar"] == ["no_sidecar.png"]
    for r in s["images"]:
        assert r["valid"], r
        assert abs(r["error_bits"]) < 0.05, r
        assert r["direction_right"]
    assert rc == 0 and "all goals hold" in text


def test_images_bad_sidecar(tmp_path):
    frames.write_frame(tmp_path / "a.pgm", np.zeros((8, 64), np.uint8))
    (tmp_path / "a.json").write_text(json.dumps({"pos": 1}))
    with pytest.raises(cmd_verify.VerifyError, match="position_mm"):
        run(["verify", "--images", str(tmp_path), "--out", str(tmp_path / "o")])


# ---------------------------------------------------------------- render


def test_render_profiles_with_truth(tmp_path, det):
    p = tmp_path / "p.txt"
    rc, text = run(["render", "-o", str(p), "--count", "6", "--seed", "3", "--cnr", "100",
                    "--dirt", "0", "--n", "1024"])
    assert rc == 0
    lines = [ln for ln in p.read_text().splitlines() if ln and not ln.startswith("#")]
    truth = [json.loads(ln) for ln in (tmp_path / "p.truth.jsonl").read_text().splitlines()]
    assert len(lines) == len(truth) == 6
    good = 0
    for ln, t in zip(lines, truth):
        prof = np.array([int(x) for x in ln.split()], dtype=np.uint16)
        assert len(prof) == 1024 and t["scene"]["n"] == 1024 and t["scene"]["cnr"] == 100
        sc = render.Scene.from_json(t["scene"])
        assert sc.truth()["position_bits"] == t["position_bits"]
        r = det.run(prof)
        if r["valid"]:
            good += 1
            assert abs(verify.wrap_error(r["position_bits"], t["position_bits"])) < 0.05
    assert good >= 5


def test_render_trajectory_frames(tmp_path):
    d = tmp_path / "traj"
    rc, text = run(["render", "--frames", "-o", str(d), "--trajectory", "trapezoid",
                    "--length-mm", "3", "--v-max", "20", "--accel", "400", "--fps", "20",
                    "--exposure-ms", "5", "--position-mm", "800", "--width", "256",
                    "--height", "32", "--band-px", "16", "--nominal", "--format", "png"])
    assert rc == 0
    recs = [json.loads(ln) for ln in (d / "truth.jsonl").read_text().splitlines()]
    assert len(recs) >= 5 and recs[0]["position_mm"] == 800.0
    assert recs[-1]["position_mm"] == pytest.approx(803.0)
    for r in recs:
        assert (d / r["file"]).is_file() and (d / r["file"]).with_suffix(".json").is_file()
        assert r["scene"]["scene"]["motion_bits"] == pytest.approx(
            abs(r["velocity_mm_s"]) * 0.005)
        assert abs(r["velocity_mm_s"]) <= 20.0 + 1e-9


@pytest.mark.parametrize("argv", [
    ["render", "--count", "0"],
    ["render", "--frames"],
    ["render", "--angle-deg", "1"],
    ["render", "--ppb", "-2"],
    ["render", "--position-mm", "70000"],
    ["render", "--tilt-deg", "5"],
    ["render", "--trajectory", "sine", "--motion-bits", "0.1"],
    ["render", "--id", "99999"],
])
def test_bad_render_options_raise_the_error_class(argv):
    with pytest.raises(cmd_render.RenderError):
        run(argv)
