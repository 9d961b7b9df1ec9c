"""The fast path of a tracked frame (firmware/src/det/fast.c, docs/tracking.md
"The fast path"), read frame after frame by build/bin/plim-detect --track on
trajectories where one of its own checks was found missing.

slow_rate, seed 1, 200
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


def test_fast_path_ink_spread_needs_both_kinds(tmp_path):
    """fast, seed 304: 87 bits in view at 2.6 px per bit, up to 7.5 m/s. The
    motion's prediction is up to 0.44 bit off; the cells read on it leave
    few rising transitions to locate, and the ink spread taken from one of
    them, itself a quarter bit off, moved the whole line: without the rule
    that the line needs FAST_MIN_KIND transitions of each kind, three
    readings of these 360 frames 0.24-0.29 bit off the truth at 43-58 times
    their sigma, where the cold reading of the same frame is within 0.002
    bit. With it those frames fall back to the tracked pipeline."""
    traj = tj.make("fast", 304, 360)
    readings, truth = read_tracked(traj, tmp_path / "fast_304.txt")
    far = []
    for i, (r, t) in enumerate(zip(readings, truth)):
        if not r["valid"]:
            continue
        err_bits = abs(r["position_um"] - t["position_um"]) / traj.pitch_um
        sigma_bits = r["sigma_um"] / traj.pitch_um
        # 5 sigma: the largest with the rule is 2.4 (frame 271, 0.013 bit);
        # without it 43-58
        if err_bits > 5 * sigma_bits:
            far.append((i, round(err_bits, 4), round(sigma_bits, 4)))
    assert not far, f"readings far off the truth for their sigma (frame, bits off, sigma bits): {far}"
    assert sum(r["valid"] for r in readings) >= 350
    assert sum(r["tracking"] for r in readings) >= 300
