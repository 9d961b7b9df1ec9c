"""`plim render --trajectory SCENARIO`, in-process through plim.cli.main: the
trajectory text form of docs/conventions.md section 8.1, the truth beside it,
the outputs' rules and the one-line error path."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from plim import cli
from plim import render as rd
from plim import trajectory as tj


def run(argv, capsys):
    out = io.StringIO()
    code = cli.main(argv, out=out)
    cap = capsys.readouterr()
    return code, out.getvalue() + cap.out, cap.err


def one_line(err, command="render"):
    assert err.count("\n") == 1, err
    assert err.startswith(f"plim {command}: error: "), err
    assert "Traceback" not in err
    return err


def test_render_a_scenario(tmp_path, capsys):
    f = tmp_path / "t.txt"
    code, out, err = run(["render", "--trajectory", "foreign", "--seed", "7", "--count", "80",
                          "-o", str(f)], capsys)
    assert code == 0 and err == ""
    truth = tmp_path / "t.truth.jsonl"
    assert f"to {f}, truth to {truth}" in out and "80 profile(s) of trajectory foreign" in out
    lines = f.read_text().splitlines()
    recs = [json.loads(s) for s in truth.read_text().splitlines()]
    assert lines[0].startswith("# plim render --trajectory: trajectory foreign, seed 7: 80 frames")
    assert len(lines) == 81 and len(recs) == 80
    t_prev = -1
    for k, (line, r) in enumerate(zip(lines[1:], recs)):
        head, rest = line.split(" ", 1)
        assert head == f"t={r['t_us']}" and r["t_us"] >= t_prev
        t_prev = r["t_us"]
        assert r["line"] == k + 2 and r["scenario"] == "foreign" and r["seed"] == 7
        samples = np.array(rest.split(" "), dtype=np.int64)
        assert len(samples) == r["scene"]["n"] and samples.min() >= 0 and samples.max() <= 65535
    # the file is the model's trajectory
    tr = tj.make("foreign", 7, 80)
    for r in recs[::9]:
        assert r == {"line": r["line"], **json.loads(json.dumps(tr.truth(r["frame"])))}
    # the same command again: the same files (an existing file is replaced, as render does)
    before = (f.read_bytes(), truth.read_bytes())
    code, _out, _err = run(["render", "--trajectory", "foreign", "--seed", "7", "--count", "80",
                            "-o", str(f)], capsys)
    assert code == 0 and (f.read_bytes(), truth.read_bytes()) == before
    code, _out, _err = run(["render", "--trajectory", "foreign", "--seed", "8", "--count", "80",
                            "-o", str(f)], capsys)
    assert code == 0 and f.read_bytes() != before[0]


def test_render_a_scenario_to_standard_output_and_a_named_truth(tmp_path, capsys):
    code, out, err = run(["render", "--trajectory", "smooth", "--count", "50", "-o", "-"], capsys)
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0].startswith("# plim render --trajectory: trajectory smooth, seed 1")
    assert len(lines) == 51 and all(s.startswith("t=") for s in lines[1:])
    t = tmp_path / "named.jsonl"
    code, out, err = run(["render", "--trajectory", "smooth", "--count", "50", "-o", "-",
                          "--truth", str(t)], capsys)
    assert code == 0 and len(t.read_text().splitlines()) == 50
    assert f"truth in {t}" in out.splitlines()[0]


def test_default_count_and_sensor_options(tmp_path, capsys):
    f = tmp_path / "d.txt"
    code, _out, _err = run(["render", "--trajectory", "slow_rate", "--ppb", "5", "--n", "512",
                            "--cnr", "50", "-o", str(f)], capsys)
    assert code == 0
    recs = [json.loads(s) for s in (tmp_path / "d.truth.jsonl").read_text().splitlines()]
    assert len(recs) == tj.DEFAULT_FRAMES
    sc = rd.Scene.from_json(recs[0]["scene"])
    assert (sc.ppb, sc.n, sc.cnr) == (5.0, 512, 50.0)


@pytest.mark.parametrize("extra,words", [
    (["--length-mm", "5"], "--length-mm is for the demo trajectories"),
    (["--fps", "30"], "--fps is for the demo trajectories"),
    (["--exposure-ms", "1"], "--exposure-ms is for the demo trajectories"),
    (["--motion-bits", "0.1"], "--motion-bits conflicts with --trajectory gap"),
    (["--position-mm", "100"], "--position-mm conflicts with --trajectory gap"),
    (["--dirt", "1"], "--dirt conflicts with --trajectory gap"),
    (["--count", "10"], "--count must be 50 or more for --trajectory gap (got 10)"),
    (["--count", "0"], "--count must be 1 or more"),
    (["--frames"], "2-D frames of a scenario are not available"),
    (["--blur-bits", "0.1"], "--blur-bits with --trajectory needs --ppb"),
    (["--degree", "7", "--id", "0"], "too short"),
    (["--ppb", "-1"], "--ppb must be greater than 0"),
])
def test_bad_options_are_one_line_exit_2(tmp_path, capsys, extra, words):
    f = tmp_path / "x.txt"
    code, out, err = run(["render", "--trajectory", "gap", "-o", str(f)] + extra, capsys)
    assert code == 2, (code, err)
    assert words in one_line(err)
    assert not f.exists() and not (tmp_path / "x.truth.jsonl").exists()


def test_an_unknown_scenario_is_a_usage_error(capsys):
    code, _out, err = run(["render", "--trajectory", "sideways", "-o", "-"], capsys)
    assert code == 2 and "invalid choice: 'sideways'" in err


@pytest.mark.parametrize("argv,code,words", [
    (["-o", "/nonexistent/x.txt"], 2, "no directory"),
    (["-o", "-", "--truth", "/nonexistent/x.jsonl"], 2, "no directory"),
    (["-o", "/proc/plim-x.txt"], 1, "cannot write /proc/plim-x.txt"),
    (["-o", "-", "--truth", "/proc/plim-x.jsonl"], 1, "cannot write /proc/plim-x.jsonl"),
])
def test_outputs_that_cannot_be_written(capsys, argv, code, words):
    got, _out, err = run(["render", "--trajectory", "drops", "--count", "50"] + argv, capsys)
    assert got == code
    assert words in one_line(err)


def test_a_directory_as_output(tmp_path, capsys):
    code, _out, err = run(["render", "--trajectory", "drops", "--count", "50", "-o",
                           str(tmp_path)], capsys)
    assert code == 2 and "is a directory" in one_line(err)


def test_the_demo_trajectories_keep_their_defaults(tmp_path, capsys):
    f = tmp_path / "demo.txt"
    code, _out, _err = run(["render", "--trajectory", "trapezoid", "--count", "5", "-o", str(f)],
                           capsys)
    assert code == 0
    recs = [json.loads(s) for s in (tmp_path / "demo.truth.jsonl").read_text().splitlines()]
    assert [r["t_s"] for r in recs] == pytest.approx([k / 30.0 for k in range(5)])
    assert recs[0]["exposure_ms"] == 2.0
    assert not f.read_text().splitlines()[1].startswith("t=")
