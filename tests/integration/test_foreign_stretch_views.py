"""Views that hold a stretch printed for another position (a repair with the
wrong piece of tape): the reading comes from the rest of the view, and the
stretch's transitions stay out of the fit (firmware/src/det/refine.c: cells
that disagree with the decoded sequence less than DET_CLUSTER_GAP cells
apart form a cluster, and no transition in or next to a cluster is located).

Half the cells of such a stretch agree with the sequence by chance, and the
transitions between them sit on the other stretch's grid: without the
cluster rule they pull the reading by up to 0.02 bit on these views (0.0203
measured; with it 0.0067)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from plim import render

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "build" / "bin" / "plim-detect"

pytestmark = pytest.mark.skipif(not BIN.is_file(), reason="run make first (build/bin/plim-detect)")


def _views():
    """30 views of 410 bits with a 40-bit foreign stretch: five shifts (whole
    and fractional bits), three places (left, right of the reference point),
    sharp and blurred."""
    for shift in (40.15, 40.2, 40.3, 77.8, 123.25):
        for lo in (-150, -100, 30):
            for blur in (0.0, 0.8):
                sc = render.Scene(n=2048, ppb=5.0, position_bits=20000.3,
                                  foreign=((lo, lo + 40, shift),), blur_px=blur, cnr=60.0,
                                  spread_bits=0.05)
                yield sc, render.render_profile(sc, np.random.default_rng(1))


def test_foreign_stretch_stays_out_of_the_fit(tmp_path):
    views = list(_views())
    path = tmp_path / "foreign.txt"
    path.write_text("".join(" ".join(map(str, p.tolist())) + "\n" for _, p in views))
    out = subprocess.run([str(BIN), str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    readings = [json.loads(x) for x in out.stdout.splitlines()]
    assert len(readings) == len(views)
    errors = []
    for (sc, _), r in zip(views, readings):
        if r["valid"]:
            errors.append(abs(r["position_um"] / 1000.0 - sc.position_bits))
    assert len(errors) >= 25, f"only {len(errors)} of {len(views)} views read valid"
    assert max(errors) <= 0.010, f"errors (bits): {sorted(round(e, 4) for e in errors)[-5:]}"


def _track(tmp_path, name, foreign):
    """plim-detect --track over a clean view (the first, cold, reading) and
    then 20 frames 1 ms apart, 0.02 bit further each, with the foreign
    stretch (lo, hi, shift) in bits about the reference point."""
    lines = []
    for k in range(21):
        sc = render.Scene(n=1024, ppb=6.0, position_bits=20000.3 + 0.02 * k,
                          foreign=() if k == 0 else (foreign,), cnr=60.0, spread_bits=0.05)
        p = render.render_profile(sc, np.random.default_rng(k))
        lines.append(f"t={1000 * k} " + " ".join(map(str, p.tolist())) + "\n")
    path = tmp_path / f"{name}.txt"
    path.write_text("".join(lines))
    out = subprocess.run([str(BIN), "--track", str(path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    readings = [json.loads(x) for x in out.stdout.splitlines()]
    assert len(readings) == 21
    assert readings[0]["valid"] and not readings[0]["tracking"]
    return [(20000.3 + 0.02 * k, r) for k, r in enumerate(readings)][1:]


@pytest.mark.parametrize("side,foreign", [("right", (15.0, 85.0, 1234.5)),
                                          ("left", (-85.0, -15.0, 777.25))])
def test_a_foreign_end_reads_from_the_rest(tmp_path, side, foreign):
    """A stretch of 70 of the view's 170 bits at one end: about a fifth of
    the view's bits disagree with the track's offset, too many for the
    whole view, so the tracked decode reads the part of the view that holds
    the reference point (firmware/src/det/detect.c, choose_part()): valid,
    tracked, with the part's bits only and the bound counting the parts."""
    readings = _track(tmp_path, side, foreign)
    valid = [(t, r) for t, r in readings if r["valid"]]
    assert len(valid) >= 18, f"{len(valid)} of 20 frames valid"
    for t, r in valid:
        assert r["tracking"]
        assert abs(r["position_um"] / 1000.0 - t) <= 0.05, (t, r["position_um"])
        assert r["bits"] <= 150, r["bits"]  # of the 171 in view


def test_a_foreign_stretch_over_the_reference_point_reads_its_own_code(tmp_path):
    """The stretch over the middle of the view, the reference point inside
    it: no part of the view both holds the reference point and agrees with
    the track (the rule itself, no part beside the reference point, is
    tests/firmware/test_track.c's test_part_of_view), so the tracked decode
    fails and the frame falls back to a cold one. That reads the interval
    around the reference point (firmware/src/det/detect.c, choose_around()):
    the stretch's own code, 777.25 bits on, a right reading of what is
    printed there, and a jump from the track. Never the tape's own code
    read across the stretch."""
    readings = _track(tmp_path, "middle", (-45.0, 40.0, 777.25))
    valid = [(t, r) for t, r in readings if r["valid"]]
    assert len(valid) >= 15, f"{len(valid)} of 20 frames valid"
    for t, r in valid:
        assert abs(r["position_um"] / 1000.0 - (t + 777.25)) <= 0.05, \
            (t, r["position_um"] / 1000.0 - t)
        assert r["bits"] <= 150, r["bits"]  # a part: of the 171 in view
    assert valid[0][1]["jump"]
