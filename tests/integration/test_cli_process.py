"""The plim command as a real process: what a user sees on the terminal.

* Ctrl-C (SIGINT to the whole process group, as a terminal sends it) ends
  with one line, ``plim verify: interrupted``, exit status 130, and no
  traceback from the parent or the worker processes.
* After ``pip install host/`` without extras, every command whose packages
  are missing stops before any work with one line naming the extra. The
  missing packages are made missing for real: a sitecustomize.py on
  PYTHONPATH puts a finder first on sys.meta_path that refuses to import them.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LIB = ROOT / "build" / "lib" / "libplim.so"
PLIM = [sys.executable, "-m", "plim.cli"]

BLOCKER = '''\
"""Test helper: make the packages named in PLIM_TEST_BLOCK impossible to import."""
import os
import sys

_BLOCK = {n for n in os.environ.get("PLIM_TEST_BLOCK", "").split(",") if n}


class _Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in _BLOCK:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _Blocked())
'''

OPTIONAL = ("pymodbus", "serial", "cv2", "matplotlib", "reportlab", "drawsvg")


def blocked_env(tmp_path: Path, block=OPTIONAL) -> dict:
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(BLOCKER)
    env = dict(os.environ, PLIM_TEST_BLOCK=",".join(block))
    env["PYTHONPATH"] = os.pathsep.join([str(site)] + [p for p in
                                                      [os.environ.get("PYTHONPATH")] if p])
    return env


# ------------------------------------------------------------------ missing extras


def test_the_blocker_blocks(tmp_path):
    env = blocked_env(tmp_path)
    for name in OPTIONAL:
        p = subprocess.run([sys.executable, "-c", f"import {name}"], env=env,
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 1 and "ModuleNotFoundError" in p.stderr, name
    p = subprocess.run([sys.executable, "-c", "import numpy, plim.cli"], env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr


# (argv, the extra named, what must not exist afterwards)
EXTRA_CASES = [
    (["tape", "--bits", "50", "-o", "{d}/t.pdf"], "pdf", ["t.pdf", "t.json"]),
    (["tape", "--bits", "50", "-o", "{d}/t.svg"], "pdf", ["t.svg", "t.json"]),
    (["tape", "--bits", "50", "-o", "{d}/t.png"], "vision", ["t.png", "t.json"]),
    (["render", "--frames", "--count", "1", "-o", "{d}/frames"], "vision", ["frames"]),
    (["verify", "--quick", "--out", "{d}/v"], "vision", ["v"]),
    (["verify", "--images", "{d}", "--out", "{d}/vi"], "vision", ["vi"]),
    (["live", "--video", "{d}/axis.avi", "--log", "{d}/live.jsonl"], "vision", ["live.jsonl"]),
    (["read", "tcp:127.0.0.1:9"], "modbus", []),
    (["monitor", "tcp:127.0.0.1:9", "--count", "1"], "modbus", []),
    (["config", "get", "tcp:127.0.0.1:9"], "modbus", []),
    (["scan", "tcp:127.0.0.1:9"], "modbus", []),
    (["identify", "tcp:127.0.0.1:9"], "modbus", []),
]


@pytest.mark.parametrize("argv,extra,absent", EXTRA_CASES,
                         ids=[" ".join(c[0][:2]) + " " + c[1] for c in EXTRA_CASES])
def test_missing_extra_one_line_before_any_work(tmp_path, argv, extra, absent):
    env = blocked_env(tmp_path)
    argv = [a.format(d=tmp_path) for a in argv]
    t0 = time.monotonic()
    p = subprocess.run(PLIM + argv, env=env, capture_output=True, text=True, timeout=120,
                       cwd=tmp_path)
    took = time.monotonic() - t0
    assert p.returncode == 1, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    assert p.stderr.count("\n") == 1, p.stderr
    assert p.stderr.startswith(f"plim {argv[0]}: error: "), p.stderr
    assert f"pip install 'plim[{extra}]'" in p.stderr, p.stderr
    assert p.stdout == ""
    for name in absent:
        assert not (tmp_path / name).exists(), f"{name} was made before the check"
    assert took < 30, f"{took:.1f} s: the check comes before any work"


def test_commands_without_extras_still_work(tmp_path):
    """The table asks for no more than a command imports: profiles need only
    numpy; a PDF tape needs reportlab, not OpenCV."""
    env = blocked_env(tmp_path)
    p = subprocess.run(PLIM + ["render", "--count", "2", "-o", str(tmp_path / "p.txt")],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert len((tmp_path / "p.txt").read_text().splitlines()) == 3
    pytest.importorskip("reportlab")
    env = blocked_env(tmp_path, block=[n for n in OPTIONAL if n != "reportlab"])
    p = subprocess.run(PLIM + ["tape", "--bits", "50", "-o", str(tmp_path / "t.pdf")],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "t.pdf").is_file() and (tmp_path / "t.json").is_file()


def test_missing_library_one_line_exit_1(tmp_path):
    pytest.importorskip("cv2")
    missing = tmp_path / "libplim.so"
    env = dict(os.environ, PLIM_LIB=str(missing))
    p = subprocess.run(PLIM + ["live", "--video", str(tmp_path / "axis.avi")], env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 1
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert p.stderr.startswith("plim live: error: ") and str(missing) in p.stderr
    assert "'make'" in p.stderr


# ------------------------------------------------------------------ Ctrl-C

PROGRESS = re.compile(r"^plim verify: \d+/\d+ \(")


@pytest.mark.skipif(not LIB.exists(), reason="run make firmware first")
@pytest.mark.parametrize("jobs", [2, 1])
def test_ctrl_c_in_verify_one_line_exit_130(tmp_path, jobs):
    pytest.importorskip("matplotlib")
    p = subprocess.Popen(PLIM + ["verify", "--quick", "--jobs", str(jobs),
                                 "--out", str(tmp_path / "v")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True,       # its own group, as a terminal job
                         # as a terminal starts it: SIGINT not ignored (a shell's
                         # background job, e.g. make run under nohup, ignores it)
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines, working = [], threading.Event()

    def read_stderr():
        for line in p.stderr:
            lines.append(line)
            if PROGRESS.match(line):
                working.set()
    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    try:
        assert working.wait(180), f"no progress line: {''.join(lines)}"
        os.killpg(p.pid, signal.SIGINT)               # Ctrl-C: every process of the group
        rc = p.wait(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    reader.join(30)
    out = p.stdout.read()
    err = "".join(lines)
    assert rc == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert [ln for ln in err.splitlines() if not PROGRESS.match(ln)] == \
        ["plim verify: interrupted"], err
    assert "all goals hold" not in out and "goal failed" not in out
    # and no worker is left behind
    deadline = time.monotonic() + 30
    while True:
        try:
            os.killpg(p.pid, 0)
        except ProcessLookupError:
            break
        assert time.monotonic() < deadline, "a worker of plim verify outlived it"
        time.sleep(0.1)


# ------------------------------------------------------------------ versions


def test_plim_detect_and_plim_sensor_report_one_firmware_version(tmp_path):
    """plim-detect --version and what a running plim-sensor reports
    (register firmware_version, through plim identify) are one version."""
    pytest.importorskip("pymodbus")
    from sensor_harness import SENSOR, Sensor

    detect = ROOT / "build" / "bin" / "plim-detect"
    if not (detect.is_file() and SENSOR.is_file()):
        pytest.skip("run make firmware first")
    p = subprocess.run([str(detect), "--version"], capture_output=True, text=True, timeout=30)
    assert p.returncode == 0
    version = re.fullmatch(r"plim-detect (\d+\.\d+)\n", p.stdout).group(1)
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source",
                     "sim:n=1024,ppb=5,start_mm=2000,amp_mm=40,period_s=4,cnr=80"])
    try:
        q = subprocess.run(PLIM + ["identify", f"tcp:127.0.0.1:{sensor.port}"],
                           capture_output=True, text=True, timeout=60)
    finally:
        assert sensor.stop() == 0
    assert q.returncode == 0, q.stderr
    info = json.loads(q.stdout)
    assert info["firmware_version"] == version
    assert info["device_identification"]["revision"] == version


# a version line quoted in the docs: `plim-sensor 0.1 (register map 3)`, or a
# shell comment after `plim --version` (README.md)
QUOTED_VERSION_RE = re.compile(r"`((plim|plim-sensor|plim-detect) \d+\.\d+[^`]*)`"
                               r"|--version\s+# ((plim|plim-sensor|plim-detect) \d+\.\d+(?:\.\d+)?)")


def test_the_version_lines_the_docs_quote_are_what_the_programs_print():
    """Every version line README.md and docs/*.md quote is, byte for byte,
    what that program's --version prints (the register map version too)."""
    binaries = {"plim": PLIM,
                "plim-sensor": [str(ROOT / "build" / "bin" / "plim-sensor")],
                "plim-detect": [str(ROOT / "build" / "bin" / "plim-detect")]}
    for name in ("plim-sensor", "plim-detect"):
        if not Path(binaries[name][0]).is_file():
            pytest.skip("run make firmware first")
    printed = {}
    for name, cmd in binaries.items():
        p = subprocess.run(cmd + ["--version"], capture_output=True, text=True, timeout=60)
        assert p.returncode == 0 and p.stderr == "", (name, p.stderr)
        printed[name] = p.stdout.rstrip("\n")
    quoted = []
    for doc in [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md")):
        for m in QUOTED_VERSION_RE.finditer(doc.read_text()):
            line, prog = (m.group(1), m.group(2)) if m.group(1) else (m.group(3), m.group(4))
            quoted.append((doc.name, prog, line))
    # the docs quote each of the three (so that a renamed format is noticed)
    assert {prog for _, prog, _ in quoted} == set(binaries), quoted
    wrong = [(doc, line, printed[prog]) for doc, prog, line in quoted if line != printed[prog]]
    assert wrong == [], wrong
