"""Views that hold a stretch printed for another position, read frame after
frame by build/bin/plim-detect, tracked (--track) and cold (every profile on
its own): no valid reading more than half a bit from a right one (the
tape's own code, or the stretch's, at the reference point). Both
trajectories are ones where a rule of a part of the view was found missing
(docs/tracking.md "Figures"):

- foreign, seed 20, 500 frames: a 361-bit view, a 99-bit stretch printed
  0.69 bit off the tape's phase in it. No decode of the whole view passes,
  and a part of it was read only on a track, so no frame ever read valid:
  a cold decode reads a part now (firmware/src/det/detect.c, part_look()).
  With the part read cold, frames 210-227 (the reference point 19-28 bits
  inside the stretch) read 0.51-0.97 bit off: a prefix of the tape's own
  code that reached across the stretch's start, its disagreements there
  within the error fraction of the whole part. A part now holds at most
  DET_PART_REACH_ERR disagreements between the reference point and its end.
- foreign, seed 12, 500 frames: a 157-bit view whose reference point stays
  inside or beside a 62-bit stretch in its middle: no prefix or suffix
  holds it. The interval around the reference point that agrees with the
  decode of its own cells (choose_around()) reads the stretch's code."""

from __future__ import annotations

import json
import subprocess

import pytest

from plim import trajectory as tj

from track_harness import BIN, read_tracked  # noqa: E402

pytestmark = pytest.mark.skipif(not BIN.is_file(), reason="run make first (build/bin/plim-detect)")


def read_cold(path):
    out = subprocess.run([str(BIN), str(path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return [json.loads(x) for x in out.stdout.splitlines()]


def wrong_frames(traj, readings, truth):
    bad = []
    for i, (r, t) in enumerate(zip(readings, truth)):
        bits = r["position_um"] / traj.pitch_um if r["valid"] else None
        if tj.is_wrong(r["valid"], bits, t["acceptable_bits"], traj.period):
            bad.append((i, bits, t["acceptable_bits"]))
    return bad


@pytest.fixture(scope="module")
def seed20(tmp_path_factory):
    traj = tj.make("foreign", 20, 500)
    path = tmp_path_factory.mktemp("foreign") / "foreign_20.txt"
    tracked, truth = read_tracked(traj, path)
    return traj, tracked, read_cold(path), truth


def test_a_cold_part_starts_the_track(seed20):
    traj, tracked, cold, truth = seed20
    # every frame holds both codes (the case stays what it was)
    assert all(t["labels"]["foreign"] and t["labels"]["both"] for t in truth)
    assert sum(r["valid"] for r in cold) >= 100
    assert sum(r["valid"] for r in tracked) >= 400
    assert any(r["valid"] for r in tracked[:10])


@pytest.mark.parametrize("column", ["tracked", "cold"])
def test_no_part_reaches_across_the_stretch(seed20, column):
    traj, tracked, cold, truth = seed20
    readings = tracked if column == "tracked" else cold
    # frames 210-227: the reference point inside the stretch, 19-28 bits in
    lo, hi, _ = traj.foreign[0]
    for j in (210, 227):
        p = traj.scene(j).position_bits
        assert lo + 18 < p < lo + 29 and p < hi
    wrong = wrong_frames(traj, readings, truth)
    assert not wrong, f"wrong readings (frame, read bits, right bits): {wrong}"


def test_the_stretch_around_the_reference_point_reads_cold(tmp_path):
    traj = tj.make("foreign", 12, 500)
    path = tmp_path / "foreign_12.txt"
    tracked, truth = read_tracked(traj, path)
    cold = read_cold(path)
    lo, hi, shift = traj.foreign[0]
    assert not wrong_frames(traj, cold, truth)
    assert not wrong_frames(traj, tracked, truth)
    # the readings of the stretch's own code: the reference point well inside it
    inside = [i for i in range(len(truth)) if lo + 24 <= traj.scene(i).position_bits <= hi - 24]
    assert len(inside) >= 50
    read = [i for i in inside if cold[i]["valid"]]
    assert len(read) * 2 >= len(inside), f"{len(read)} of {len(inside)} read cold"
    for i in read:
        bits = cold[i]["position_um"] / traj.pitch_um
        want = (traj.scene(i).position_bits + shift) % traj.period
        assert abs((bits - want + traj.period / 2) % traj.period - traj.period / 2) < 0.5


def test_a_cold_part_of_a_slipped_grid_is_not_read(tmp_path):
    """slow_rate, seed 12, frame 476: no other thing in view, but a grid
    that slipped (pitch 3.28 px per bit at the reference point, the tape's
    3.02): the whole view disagrees in 45 of 194 cells, and a part of it
    read cold agreed with the code in 107 of 116, 0.82 bit off the truth.
    With no track to hold its scale against (firmware/device/measure.c does
    that for tracked readings), a part read cold must stay within half the
    error fraction (DET_PART_COLD_ERR_DIV)."""
    traj = tj.make("slow_rate", 12, 500)
    truth = traj.truth(476)
    assert not truth["labels"]["foreign"] and not truth["labels"]["joint"]
    path = tmp_path / "slow_rate_12_476.txt"
    path.write_text(" ".join(map(str, traj.profile(476).tolist())) + "\n")
    (r,) = read_cold(path)
    bits = r["position_um"] / traj.pitch_um if r["valid"] else None
    assert not tj.is_wrong(r["valid"], bits, truth["acceptable_bits"], traj.period), r
    assert r["errors"] >= 40  # the case stays what it was: the whole view's count
