"""tools/bench_tracking.py as a process, on a small run: its outputs, its
figures against the trajectories it names, its exit status and bad options."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from plim import trajectory as tj

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "build" / "bin" / "plim-detect"
TOOL = ROOT / "tools" / "bench_tracking.py"

pytestmark = pytest.mark.skipif(not BIN.is_file(), reason="run make first (build/bin/plim-detect)")


def test_a_small_run(tmp_path):
    r = subprocess.run([sys.executable, str(TOOL), "--per-scenario", "1", "--frames", "50",
                        "--seed", "5", "--out", str(tmp_path)], capture_output=True, text=True,
                       timeout=600)
    s = json.loads((tmp_path / "tracking.json").read_text())
    md = (tmp_path / "tracking.md").read_text()
    assert r.stdout.startswith(md)
    assert s["trajectories"] == len(tj.SCENARIOS) and s["frames_total"] == 50 * len(tj.SCENARIOS)
    assert [(p["scenario"], p["seed"]) for p in s["per_trajectory"]] == [
        (scn, 5) for scn in tj.SCENARIOS]
    for p in s["per_trajectory"]:
        assert p["describe"] == tj.make(p["scenario"], 5, 50).describe()
    assert sum(p["cold_wrong"] for p in s["per_trajectory"]) == s["overall"]["cold"]["wrong"]
    failed = [g for g in s["goals"] if not g["ok"]]
    assert r.returncode == (1 if failed else 0), r.stderr
    for g in failed:
        assert f"bench_tracking: goal failed: {g['goal']} on {g['scope']}" in r.stdout
    if not s["detector"]["track"]:
        assert "Tracked column: NOT AVAILABLE" in md and failed
    # the cost of a tracked frame, on smooth seed 1: instructions (callgrind,
    # a note instead when valgrind is missing) and time, each against cold
    cost = {g["goal"]: g for g in s["goals"] if g["scope"] == "smooth seed 1, 200 frames"}
    assert set(cost) == {"tracked / cold instructions <= 0.25", "tracked / cold time <= 0.25"}
    for g in cost.values():
        assert (g["value"] is not None and 0.0 < g["value"] < 1.0) or g["note"]
        assert g["ok"] == (g["value"] is not None and g["value"] <= 0.25)
        assert f"| {g['scope']} | {g['goal']} |" in md


@pytest.mark.parametrize("argv,words", [
    (["--per-scenario", "0"], "--per-scenario must be in 1..1000"),
    (["--frames", "10"], "--frames must be in 50..100000"),
    (["--detect", "/nonexistent/x"], "--detect /nonexistent/x: no such file"),
])
def test_bad_options(tmp_path, argv, words):
    r = subprocess.run([sys.executable, str(TOOL), "--out", str(tmp_path)] + argv,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and words in r.stderr
