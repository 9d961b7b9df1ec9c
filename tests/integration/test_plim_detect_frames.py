"""plim-detect --frame (docs/conventions.md section 5): frames rendered with exact ground truth."""

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from plim import frames, render

ROOT = Path(__file__).resolve().parents[2]
DETECT = ROOT / "build" / "bin" / "plim-detect"


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    if not DETECT.exists():
        pytest.skip("build/bin/plim-detect is missing: run `make firmware` first")
    d = tmp_path_factory.mktemp("frames")
    rng = np.random.default_rng(42)
    cases = []
    for i in range(16):
        sc = render.sample_scene(rng, n=1024, dirt=(), cnr=float(rng.uniform(30, 300)))
        fs = frames.FrameScene(sc, width=1024, height=96, band_px=36,
                               lateral_px=float(rng.uniform(-15, 15)),
                               angle_deg=float(rng.uniform(-3, 3)))
        path = d / f"f{i:02d}.pgm"
        frames.write_frame(path, frames.render_frame(fs, rng))
        cases.append((path, fs.truth()))
    return cases


def run(*args):
    return subprocess.run([str(DETECT), *map(str, args)], capture_output=True, text=True)


def test_frames_read_at_the_foot_of_the_perpendicular(rendered):
    p = run("--frame", *[c[0] for c in rendered])
    assert p.returncode == 0, p.stderr
    lines = [json.loads(l) for l in p.stdout.splitlines()]
    assert len(lines) == len(rendered)
    errs = []
    for r, (path, t) in zip(lines, rendered):
        assert r["frame"] == str(path)
        for key in ("valid", "position_um", "bit_index", "ppb", "direction", "quality",
                    "bits", "errors", "status", "lateral_px", "angle_deg"):
            assert key in r
        if not r["valid"]:
            continue
        e = r["position_um"] / 1000.0 / t["pitch_mm"] - t["position_bits"]
        assert abs(e) < 0.5, (path, r, t)          # never a wrong reading
        errs.append(e)
        assert r["direction"] == t["direction"]
        assert abs(r["lateral_px"] - t["lateral_px"]) < 3.0
        assert abs(r["angle_deg"] - t["angle_deg"]) < 0.5
        assert abs(r["ppb"] / t["ppb"] - 1.0) < 0.02
    assert len(errs) >= 14
    rms = math.sqrt(sum(x * x for x in errs) / len(errs))
    assert rms < 0.03, rms


def test_bad_frames_are_bad_input_and_the_rest_read(rendered, tmp_path):
    not_pgm = tmp_path / "x.pgm"
    not_pgm.write_text("hello")
    narrow = tmp_path / "narrow.pgm"
    frames.write_frame(narrow, np.zeros((32, 64), dtype=np.uint8))
    good = rendered[0][0]
    p = run("--frame", not_pgm, good, narrow, tmp_path / "missing.pgm")
    assert p.returncode == 1
    lines = [json.loads(l) for l in p.stdout.splitlines()]
    assert [l["status"] for l in lines][0] == "bad_input"
    assert lines[1]["frame"] == str(good) and lines[1]["status"] != "bad_input"
    assert lines[2]["status"] == "bad_input" and lines[3]["status"] == "bad_input"
    assert "not a binary PGM" in p.stderr and "128..4096" in p.stderr
    assert "missing.pgm" in p.stderr


def test_frame_without_tape_is_not_valid(tmp_path):
    if not DETECT.exists():
        pytest.skip("build/bin/plim-detect is missing")
    rng = np.random.default_rng(3)
    f = tmp_path / "noise.pgm"
    frames.write_frame(f, rng.integers(0, 255, (96, 1024), dtype=np.uint8))
    p = run("--frame", f)
    assert p.returncode == 0
    assert json.loads(p.stdout)["valid"] is False


def test_frame_option_errors():
    if not DETECT.exists():
        pytest.skip("build/bin/plim-detect is missing")
    p = run("--frame")
    assert p.returncode == 2 and "--frame needs at least one FRAME.pgm" in p.stderr
    p = run("--frame", "--markers", "7", "x.pgm")
    assert p.returncode == 2
