"""plim verify --trajectories, in-process through plim.cli.main, against the
real build/bin/plim-detect: the report, the plots, the figures recomputed
from a direct run of plim-detect, the exit status, the error paths. The
tracked column needs `plim-detect --track` (docs/conventions.md section
8.4): the tests of it skip, saying so, while the program has none."""

from __future__ import annotations

import io
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from plim import cli, verify  # noqa: E402
from plim import trajectory as tj  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "build" / "bin" / "plim-detect"
LIB = ROOT / "build" / "lib" / "libplim.so"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
COUNT, FRAMES = 1, 60

pytestmark = pytest.mark.skipif(not (BIN.is_file() and LIB.is_file()),
                                reason="run make first (build/bin/plim-detect, libplim.so)")


def run(argv, capsys=None):
    out = io.StringIO()
    code = cli.main(argv, out=out)
    err = capsys.readouterr().err if capsys else ""
    return code, out.getvalue(), err


@pytest.fixture(scope="module")
def caps():
    return verify.probe_detect(str(BIN))


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("vtraj")
    code, text, _err = run(["verify", "--trajectories", "--count", str(COUNT), "--frames",
                            str(FRAMES), "--seed", "3", "--out", str(d), "--no-progress"])
    return code, text, d, json.loads((d / "summary.json").read_text())


def test_report_plots_and_files(small):
    code, text, d, s = small
    report = (d / "report.md").read_text()
    assert report.startswith("# plim verify --trajectories")
    for scn in tj.SCENARIOS:
        png = d / f"traj_{scn}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC
        assert f"]({png.name})" in report
        assert f"| {scn} | {COUNT} | {FRAMES} |" in report
        assert f"plim verify: {scn}: {FRAMES} frames" in text
    assert s["trajectories"] == COUNT * len(tj.SCENARIOS)
    assert s["frames_total"] == COUNT * FRAMES * len(tj.SCENARIOS)
    rows = [json.loads(x) for x in (d / "trajectories.jsonl").read_text().splitlines()]
    assert [(r["scenario"], r["seed"]) for r in rows] == [(scn, 3) for scn in tj.SCENARIOS]
    assert f"report {d / 'report.md'}" in text


def test_the_tracked_column_says_whether_it_was_measured(small, caps):
    code, text, d, s = small
    report = (d / "report.md").read_text()
    assert s["detector"]["track"] == caps["track"]
    if caps["track"]:
        assert "NOT AVAILABLE" not in report
        assert all(f["tracked"]["available"] for f in s["scenarios"].values())
    else:
        assert f"Tracked column: NOT AVAILABLE, {caps['track_note']}" in report
        assert "tracked: not available" in text.splitlines()[0]
        assert s["overall"]["tracked"]["valid_after_first_pct"] is None
        assert s["overall"]["sigma"] is None
        nm = [g for g in s["goals"] if g["note"].startswith("not measured")]
        assert {g["goal"] for g in nm} >= {"wrong readings = 0 (tracked)",
                                            "within 3 sigma >= 99.5 %"}
        assert code == 1 and not s["ok"]


def test_exit_status_says_whether_the_goals_hold(small):
    code, text, d, s = small
    failed = [g for g in s["goals"] if not g["ok"]]
    assert code == (1 if failed else 0) and s["ok"] == (not failed)
    for g in failed:
        assert f"goal failed: {g['goal']} on {g['scope']}" in text
    # the cold column: no wrong reading is a goal of every scenario
    cold = {g["scope"]: g for g in s["goals"] if g["goal"] == "wrong readings = 0 (cold)"}
    assert set(cold) == set(tj.SCENARIOS)
    for scn, g in cold.items():
        assert g["value"] == s["scenarios"][scn]["cold"]["wrong"] and g["ok"] == (g["value"] == 0)


def direct_cold(scenario, seed, frames, tmp_path):
    """The trajectory rendered again and read by plim-detect here."""
    tr = tj.make(scenario, seed, frames)
    f = tmp_path / f"{scenario}.txt"
    truth = []
    with open(f, "w") as out:
        out.write("# direct\n")
        for line, prof, rec in tr.records():
            out.write(" ".join(map(str, prof.tolist())) + "\n")
            truth.append(rec)
    r = subprocess.run([str(BIN), str(f)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return tr, truth, [json.loads(x) for x in r.stdout.splitlines()]


def test_cold_figures_match_a_direct_run(small, tmp_path):
    code, text, d, s = small
    rows = {r["scenario"]: r for r in
            (json.loads(x) for x in (d / "trajectories.jsonl").read_text().splitlines())}
    for scn in tj.SCENARIOS:
        row = rows[scn]
        tr, truth, reads = direct_cold(scn, 3, FRAMES, tmp_path)
        assert row["t_us"] == [int(t) for t in tr.t_us]
        assert row["acceptable_bits"] == [t["acceptable_bits"] for t in truth]
        valid = [o["valid"] for o in reads]
        assert row["cold"]["valid"] == valid
        bits = [o["position_um"] / tr.pitch_um if o["valid"] else None for o in reads]
        for a, b in zip(row["cold"]["bits"], bits):
            assert (a is None) == (b is None) and (a is None or abs(a - b) < 1e-5)
        wrong = [tj.is_wrong(v, b, t["acceptable_bits"], tr.period)
                 for v, b, t in zip(valid, bits, truth)]
        fig = s["scenarios"][scn]
        assert fig["cold"]["wrong"] == sum(wrong)
        # valid among the frames with tape in view, from the first valid reading on
        readable = np.array([bool(t["acceptable_bits"]) for t in truth])
        first = [i for i, v in enumerate(valid) if v]
        tracked = row["tracked"]
        if tracked is not None:
            first += [i for i, v in enumerate(tracked["valid"]) if v][:1]
        start = min(first) if first else 0
        sel = readable & (np.arange(FRAMES) >= start)
        assert fig["counted"] == int(sel.sum())
        if sel.sum():
            want = 100.0 * (np.array(valid) & sel).sum() / sel.sum()
            assert fig["cold"]["valid_after_first_pct"] == pytest.approx(want)


def test_tracked_readings(small, caps):
    if not caps["track"]:
        pytest.skip(f"tracked column not measured: {caps['track_note']}")
    code, text, d, s = small
    n = no = used = valid = 0
    within = [0, 0, 0]
    for r in (json.loads(x) for x in (d / "trajectories.jsonl").read_text().splitlines()):
        t = r["tracked"]
        assert len(t["valid"]) == FRAMES and len(t["sigma_bits"]) == FRAMES
        assert all(isinstance(j, bool) for j in t["jump"] + t["tracking"])
        for i, v in enumerate(t["valid"]):
            if not v:
                continue
            valid += 1
            used += t["tracking"][i]
            if t["wrong"][i]:
                continue
            sig = t["sigma_bits"][i]
            if sig is None or sig <= 0:
                no += 1
                continue
            n += 1
            e = abs(tj.error_bits(t["bits"][i], r["acceptable_bits"][i], 65535))
            for k in range(3):
                within[k] += e <= (k + 1) * sig
    o = s["overall"]
    assert (o["sigma"]["n"], o["sigma"]["no_sigma"]) == (n, no)
    assert o["tracking_pct"] == pytest.approx(100.0 * used / valid)
    for k in range(3):
        want = 100.0 * within[k] / n if n else None
        assert o["sigma"][f"within_{k + 1}sigma_pct"] == pytest.approx(want)


@pytest.mark.parametrize("extra,words", [
    (["--count", "0"], "--count must be in 1..1000"),
    (["--frames", "10"], "--frames must be in 50..100000"),
    (["--scenario", "sideways"], "--scenario sideways: no such scenario"),
    (["--images", "."], "give --trajectories or --images, not both"),
    (["--quick"], "--quick and --scale are for the sweeps"),
    (["--detect", "/nonexistent/plim-detect"], "--detect /nonexistent/plim-detect: no such file"),
])
def test_bad_options_exit_2(tmp_path, capsys, extra, words):
    code, _text, err = run(["verify", "--trajectories", "--out", str(tmp_path / "o")] + extra,
                           capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("plim verify: error: ") and words in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("flag", [["--count", "2"], ["--frames", "100"],
                                  ["--scenario", "gap"]])
def test_trajectory_options_need_trajectories(tmp_path, capsys, flag):
    code, _text, err = run(["verify", "--out", str(tmp_path)] + flag, capsys)
    assert code == 2 and f"{flag[0]} is for --trajectories" in err


def test_a_program_that_is_not_the_detector(tmp_path, capsys):
    """A program that reads nothing: a failure while working, one line, exit 1."""
    code, _text, err = run(["verify", "--trajectories", "--scenario", "smooth", "--count", "1",
                            "--frames", "50", "--detect", "/bin/true", "--out", str(tmp_path),
                            "--no-progress"], capsys)
    assert code == 1
    assert err.count("\n") == 1 and "plim-detect: no reading for profile line 2" in err
    noexec = tmp_path / "plim-detect"
    noexec.write_text("#!/bin/sh\n")
    os.chmod(noexec, 0o644)
    code, _text, err = run(["verify", "--trajectories", "--detect", str(noexec), "--out",
                            str(tmp_path), "--no-progress"], capsys)
    assert code == 1 and "is not executable" in err and err.count("\n") == 1


def test_one_scenario(tmp_path, capsys):
    code, text, _err = run(["verify", "--trajectories", "--scenario", "kidnap", "--count", "2",
                            "--frames", "200", "--out", str(tmp_path), "--no-progress"], capsys)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert list(s["scenarios"]) == ["kidnap"] and s["trajectories"] == 2
    assert s["overall"]["kidnaps"] >= 2
    assert s["scenarios"]["kidnap"]["cold"]["wrong"] == 0
