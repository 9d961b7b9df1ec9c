"""plim live on a video file made from rendered frames (no camera, no display)."""

import io
import json

import cv2
import numpy as np

from plim import cli, frames, render


def make_video(path, truths):
    rng = np.random.default_rng(11)
    writer = None
    for pos in truths:
        sc = render.Scene(n=640, ppb=6.2, position_bits=pos, cnr=80.0)
        fs = frames.FrameScene(sc, width=640, height=64, band_px=30)
        img = frames.render_frame(fs, rng)
        if img.dtype != np.uint8:
            img = (img >> 8).astype(np.uint8)
        if writer is None:
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0,
                                     (img.shape[1], img.shape[0]), False)
            assert writer.isOpened()
        writer.write(img)
    writer.release()


def test_live_reads_a_video_and_logs_every_frame(tmp_path):
    truths = [30000.3, 30002.1, 30004.7, 30007.2]
    video = tmp_path / "axis.avi"
    make_video(video, truths)
    log = tmp_path / "live.jsonl"
    outdir = tmp_path / "annotated"
    out = io.StringIO()
    rc = cli.main(["live", "--video", str(video), "--log", str(log), "--out", str(outdir)],
                  out=out)
    assert rc == 0
    assert "4 frames" in out.getvalue()
    readings = [json.loads(l) for l in log.read_text().splitlines()]
    assert len(readings) == 4
    for r, t in zip(readings, truths):
        assert r["valid"], r
        # MJPG compression moves edges a little; a tenth of a bit is plenty
        assert abs(r["position_bits"] - t) < 0.1
    pngs = sorted(outdir.glob("live_*.png"))
    assert len(pngs) == 4
    img = cv2.imread(str(pngs[0]))
    assert img.shape[:2] == (64, 640)
    # the band outline is drawn in green for a valid reading
    lo, hi = readings[0]["rows"]
    assert tuple(img[lo, 5]) == (0, 200, 0)


def test_live_bad_input_one_line_error(tmp_path, capsys):
    rc = cli.main(["live", "--video", str(tmp_path / "missing.avi")], out=io.StringIO())
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot open video" in err
    rc = cli.main(["live", "--video", "x.avi", "--id", "5000"], out=io.StringIO())
    assert rc == 2
