"""plim.cli.main's one error path, in-process: every failure is one line on
standard error, ``plim COMMAND: error: ...``, exit status 1 (while working)
or 2 (a bad option value, before any work); --version; the pitch in mm or um.
(tests/integration/test_cli_process.py runs the real processes: Ctrl-C,
missing packages.)"""

from __future__ import annotations

import importlib.metadata
import io
import json
from pathlib import Path

import pytest

import plim
from plim import cli

ROOT = Path(__file__).resolve().parents[2]


def run(argv, capsys):
    """(exit status, stdout written to out, stderr) of cli.main(argv)."""
    out = io.StringIO()
    code = cli.main(argv, out=out)
    cap = capsys.readouterr()
    return code, out.getvalue() + cap.out, cap.err


def one_line(err: str, command: str) -> str:
    assert err.count("\n") == 1, err
    assert err.startswith(f"plim {command}: error: "), err
    assert "Traceback" not in err
    return err


# ------------------------------------------------------------------ --version


def test_version_from_the_one_constant(capsys):
    with pytest.raises(SystemExit) as e:   # argparse's version action, as from a shell
        cli.make_parser().parse_args(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out == f"plim {plim.__version__}\n"
    code, out, err = run(["--version"], capsys)
    assert code == 0 and out == f"plim {plim.__version__}\n" and err == ""
    # the installed metadata is made from the same constant (pyproject: dynamic)
    assert importlib.metadata.version("plim") == plim.__version__


def test_pyproject_reads_the_version_constant():
    text = (ROOT / "host" / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in text
    assert 'version = { attr = "plim.__version__" }' in text


# ------------------------------------------------------------------ files that cannot be written

def needs(argv):
    """Skip unless the optional packages the command imports are installed."""
    for name in cli.requirements(cli.make_parser().parse_args(argv))[0]:
        pytest.importorskip(name)


@pytest.mark.parametrize("argv,command,words", [
    # /proc takes no new files, not even from root: the OS refuses while working (1)
    (["render", "--count", "1", "-o", "/proc/plim-x.txt"], "render", "/proc/plim-x.txt"),
    (["render", "--count", "1", "-o", "-", "--truth", "/proc/plim-x.jsonl"], "render",
     "/proc/plim-x.jsonl"),
    (["render", "--frames", "--count", "1", "-o", "/proc/plim-frames"], "render",
     "/proc/plim-frames"),
    (["tape", "--bits", "50", "-o", "/proc/plim-x.pdf"], "tape", "/proc/plim-x.pdf"),
    (["tape", "--bits", "50", "-o", "/proc/plim-x.svg"], "tape", "/proc/plim-x.svg"),
    (["tape", "--bits", "50", "-o", "/proc/plim-x.png", "--dpi", "300"], "tape",
     "/proc/plim-x.png"),
])
def test_write_failure_is_one_line_exit_1(capsys, argv, command, words):
    needs(argv)
    code, _out, err = run(argv, capsys)
    one_line(err, command)
    assert code == 1, err
    assert words in err and "No such file or directory" in err, err


@pytest.mark.parametrize("argv,command,words", [
    # a directory that does not exist: a bad option value, found before any work (2)
    (["render", "--count", "1", "-o", "/nonexistent/x.txt"], "render", "no directory"),
    (["render", "--count", "1", "-o", "-", "--truth", "/nonexistent/x.jsonl"], "render",
     "--truth"),
    (["tape", "--bits", "50", "-o", "/nonexistent/x.pdf"], "tape", "no directory"),
])
def test_missing_output_directory_is_one_line_exit_2(capsys, argv, command, words):
    needs(argv)
    code, _out, err = run(argv, capsys)
    one_line(err, command)
    assert code == 2, err
    assert words in err, err


# ------------------------------------------------------------------ the firmware core library


def test_missing_library_named_with_how_to_build_it(tmp_path, monkeypatch, capsys):
    pytest.importorskip("matplotlib")
    missing = tmp_path / "no" / "libplim.so"
    monkeypatch.setenv("PLIM_LIB", str(missing))
    for argv, command in ((["live", "--video", str(tmp_path / "axis.avi")], "live"),
                          (["verify", "--quick", "--out", str(tmp_path / "v")], "verify"),
                          (["verify", "--images", str(tmp_path), "--out", str(tmp_path / "v")],
                           "verify")):
        code, _out, err = run(argv, capsys)
        one_line(err, command)
        assert code == 1, err
        assert str(missing) in err and "PLIM_LIB" in err and "'make'" in err, err
    assert not (tmp_path / "v").exists()          # before any work


def test_unloadable_library_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    pytest.importorskip("cv2")
    bad = tmp_path / "libplim.so"
    bad.write_text("not a shared library\n")
    monkeypatch.setenv("PLIM_LIB", str(bad))
    code, _out, err = run(["live", "--video", str(tmp_path / "axis.avi")], capsys)
    one_line(err, "live")
    assert code == 1 and "cannot load" in err and str(bad) in err, err


def test_lib_option_naming_a_missing_file_is_a_usage_error(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    code, _out, err = run(["verify", "--quick", "--lib", str(tmp_path / "x.so"),
                           "--out", str(tmp_path / "v")], capsys)
    one_line(err, "verify")
    assert code == 2 and "--lib" in err


# ------------------------------------------------------------------ units: mm or um


def test_tape_pitch_in_um_is_the_same_tape(tmp_path, capsys):
    pytest.importorskip("reportlab")
    code, _out, err = run(["tape", "--bits", "60", "--pitch-mm", "0.5", "-o",
                           str(tmp_path / "a.pdf")], capsys)
    assert code == 0, err
    code, _out, err = run(["tape", "--bits", "60", "--pitch-um", "500", "-o",
                           str(tmp_path / "b.pdf")], capsys)
    assert code == 0, err
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab")
    assert a["pitch_mm"] == b["pitch_mm"] == 0.5 and a["pitch_um"] == b["pitch_um"] == 500
    assert a["segments"] == b["segments"]


@pytest.mark.parametrize("command,extra", [
    ("tape", ["--bits", "50", "-o", "x.pdf"]),
    ("render", ["--count", "1"]),
    ("live", ["--video", "x.avi"]),
    ("families", []),
])
def test_pitch_mm_and_um_exclude_each_other(capsys, command, extra):
    code, _out, err = run([command, "--pitch-mm", "1", "--pitch-um", "1000", *extra], capsys)
    assert code == 2
    assert "--pitch-um: not allowed with argument --pitch-mm" in err, err


def test_tape_pitch_must_be_whole_um(tmp_path, capsys):
    code, _out, err = run(["tape", "--bits", "50", "--pitch-mm", "0.3333", "-o",
                           str(tmp_path / "x.pdf")], capsys)
    one_line(err, "tape")
    assert code == 2 and "whole number of um" in err
    assert list(tmp_path.iterdir()) == []


def test_live_pitch_in_mm_or_um(tmp_path, capsys):
    code, _out, err = run(["live", "--video", str(tmp_path / "x.avi"), "--pitch-um", "0.5"],
                          capsys)
    one_line(err, "live")
    assert code == 2 and "--pitch-um 0.5" in err


def test_families_pitch_in_um(capsys):
    code, a, _ = run(["families", "--pitch-mm", "0.5"], capsys)
    assert code == 0
    code, b, _ = run(["families", "--pitch-um", "500"], capsys)
    assert code == 0 and a == b
    assert "\t32.767\t" in a          # degree 15: 32767 bits of 0.5 mm


# ------------------------------------------------------------------ verify --help


def test_verify_help_says_how_images_are_read(capsys):
    with pytest.raises(SystemExit):
        cli.make_parser().parse_args(["verify", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "not the firmware's frame stage" not in text
    assert "the firmware's frame stage (through libplim.so)" in text
    assert "band_rows" in text and "plain sum of those rows" in text
    docs = " ".join((ROOT / "docs" / "tools.md").read_text().split())
    assert "firmware's own frame stage" in docs and "band_rows" in docs
