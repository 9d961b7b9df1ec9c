"""`plim render --trajectory` output read by build/bin/plim-detect, line by line
(docs/conventions.md sections 8.1 and 8.4): the t= token, the cold detector
never wrong on any scenario, and --track's fields. What the program does not
do yet is skipped, saying what is missing."""

from __future__ import annotations

import io
import json
import subprocess
from pathlib import Path

import pytest

from plim import cli, verify
from plim import trajectory as tj

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "build" / "bin" / "plim-detect"
FRAMES = 120

pytestmark = pytest.mark.skipif(not BIN.is_file(), reason="run make first (build/bin/plim-detect)")


@pytest.fixture(scope="module")
def caps():
    return verify.probe_detect(str(BIN))


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """Every scenario rendered by plim render --trajectory: {scenario: (file, truth)}."""
    d = tmp_path_factory.mktemp("traj")
    out = {}
    for scn in tj.SCENARIOS:
        f = d / f"{scn}.txt"
        code = cli.main(["render", "--trajectory", scn, "--seed", "11", "--count", str(FRAMES),
                         "-o", str(f)], out=io.StringIO())
        assert code == 0
        truth = [json.loads(s) for s in (d / f"{scn}.truth.jsonl").read_text().splitlines()]
        out[scn] = (f, truth)
    return out


def detect(*args):
    return subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def check_readings(stdout, truth, what):
    reads = [json.loads(s) for s in stdout.splitlines()]
    assert [o["line"] for o in reads] == [t["line"] for t in truth], what
    wrong = []
    for o, t in zip(reads, truth):
        b = o["position_um"] / 1000.0 if o["valid"] else None
        if tj.is_wrong(o["valid"], b, t["acceptable_bits"], 65535):
            wrong.append((t["frame"], b, t["acceptable_bits"]))
    assert not wrong, (what, wrong[:5])
    return reads


def test_plim_detect_reads_the_t_token(rendered, caps):
    if not caps["t_token"]:
        pytest.skip(caps["t_note"])
    for scn, (f, truth) in rendered.items():
        r = detect(f)
        assert r.returncode == 0, (scn, r.stderr)
        reads = check_readings(r.stdout, truth, scn)
        assert all(o["status"] != "bad_input" for o in reads)


def test_cold_never_wrong_line_for_line(rendered, tmp_path):
    """The same profiles without the t= tokens: one reading per line, in order,
    and no wrong reading in any scenario (a view without tape: not valid)."""
    valid = 0
    for scn, (f, truth) in rendered.items():
        plain = tmp_path / f"{scn}.plain.txt"
        plain.write_text("".join(s.split(" ", 1)[1] if s.startswith("t=") else s
                                 for s in f.read_text().splitlines(keepends=True)))
        r = detect(plain)
        assert r.returncode == 0, (scn, r.stderr)
        reads = check_readings(r.stdout, truth, scn)
        valid += sum(o["valid"] for o in reads)
        for o, t in zip(reads, truth):
            if not t["acceptable_bits"]:
                assert not o["valid"]
    assert valid > 0.7 * FRAMES * len(tj.SCENARIOS)


def test_track_gives_its_fields_and_is_never_wrong(rendered, caps):
    if not caps["track"]:
        pytest.skip(caps["track_note"])
    for scn, (f, truth) in rendered.items():
        r = detect("--track", f)
        assert r.returncode == 0, (scn, r.stderr)
        reads = check_readings(r.stdout, truth, scn)
        for o in reads:
            assert isinstance(o["tracking"], bool) and isinstance(o["jump"], bool)
            assert o["sigma_um"] is None or isinstance(o["sigma_um"], (int, float))
            if o["valid"]:      # (its calibration: plim verify --trajectories)
                assert isinstance(o["sigma_um"], (int, float)) and o["sigma_um"] >= 0
            else:
                assert not o["jump"]
