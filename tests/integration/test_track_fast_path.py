"""The fast path of a tracked frame (firmware/src/det/fast.c, docs/tracking.md
"The fast path"), read frame after frame by build/bin/plim-detect --track on a
trajectory where its own check was found missing: slow_rate, seed 1, 200
frames at 25 frames/s. There the motion's prediction is sometimes half a bit
off; the grid moved there reads the cells by each transition grey, leaves
their transitions out of the coverage count, and finds the others half a bit
away, where the outliers rule keeps one side only. Without the check that the
fit moved the predicted grid by at most FAST_MAX_MOVE_Q16 (0.15 bit), 12
readings were 0.11-0.12 bit off the truth with a sigma of under 0.006 bit;
with it those frames fall back to the tracked pipeline and every reading is
within 0.03 bit."""

from __future__ import annotations

import pytest

from plim import trajectory as tj

from track_harness import BIN, read_tracked  # noqa: E402

pytestmark = pytest.mark.skipif(not BIN.is_file(), reason="run make first (build/bin/plim-detect)")


def test_fast_path_half_bit_off_not_taken(tmp_path):
    traj = tj.make("slow_rate", 1, 200)
    path = tmp_path / "slow_rate_1.txt"
    readings, truth = read_tracked(traj, path)
    far = []
    for i, (r, t) in enumerate(zip(readings, truth)):
        if not r["valid"]:
            continue
        err_bits = abs(r["position_um"] - t["position_um"]) / traj.pitch_um
        # 0.03 bit: about 9 of the largest sigma of this trajectory (0.0034
        # bit); the readings the checks keep out were 0.11-0.12 bit off
        if err_bits > 0.03:
            far.append((i, round(err_bits, 4), r["sigma_um"]))
    assert not far, f"readings far off the truth (frame, bits off, sigma um): {far}"
    assert sum(r["valid"] for r in readings) >= 190  # the tape is read
    assert sum(r["tracking"] for r in readings) >= 150  # and tracked
