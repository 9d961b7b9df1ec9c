"""Views that hold a joint, read frame after frame by build/bin/plim-detect
--track: no valid reading more than half a bit off the truth. The
trajectories are ones where a rule of the detector was found missing (each
gave a wrong tracked reading without it, docs/tracking.md "Figures"):

- gap, seed 8, 300 frames, frame 18: a grid that slipped across the joint;
  the transitions next to cells that disagree with the decoded sequence
  pulled the fit 0.53 bit off (firmware/src/det/refine.c leaves them out);
- gap, seed 17, 500 frames, frame 142: a grid stretched over a view half
  taken by a joint, 0.84 bit off before firmware/device/measure.c held a
  tracked reading to the track's scale (that rule's own fixture is
  test_scale_change in tests/firmware/test_measure.c; since the refine.c
  rule above, this frame no longer reads wrong without it either)."""

from __future__ import annotations

import pytest

from plim import trajectory as tj

from track_harness import BIN, read_tracked  # noqa: E402

pytestmark = pytest.mark.skipif(not BIN.is_file(), reason="run make first (build/bin/plim-detect)")


@pytest.mark.parametrize("seed,frames,frame", [(8, 300, 18), (17, 500, 142)])
def test_no_wrong_tracked_reading_across_a_joint(tmp_path, seed, frames, frame):
    traj = tj.make("gap", seed, frames)
    path = tmp_path / f"gap_{seed}.txt"
    readings, truth = read_tracked(traj, path)
    # the frame named is one the tape holds (the case stays what it was)
    assert truth[frame]["labels"]["joint"] and truth[frame]["acceptable_bits"]
    wrong = []
    for i, (r, t) in enumerate(zip(readings, truth)):
        bits = r["position_um"] / traj.pitch_um if r["valid"] else None
        if tj.is_wrong(r["valid"], bits, t["acceptable_bits"], traj.period):
            wrong.append((i, bits, t["acceptable_bits"]))
    assert not wrong, f"wrong readings (frame, read bits, right bits): {wrong}"
    assert sum(r["valid"] for r in readings) > frames // 5  # the test still reads the tape
