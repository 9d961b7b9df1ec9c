"""make install stages the sensor as a systemd service: the binaries, the
unit (ExecStart pointing at the installed binary), the settings file; the
unit's command line, with the settings file's variables, starts a sensor."""

from __future__ import annotations

import shlex
import subprocess
from pathlib import Path

from sensor_harness import ROOT, Sensor


def test_make_install_stages_a_service_whose_command_line_starts_the_sensor(tmp_path):
    stage = tmp_path / "stage"
    r = subprocess.run(["make", "-s", "install", f"DESTDIR={stage}", "PREFIX=/usr"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    unit = (stage / "etc/systemd/system/plim-sensor.service").read_text()
    assert "@" not in unit.split("[Service]")[1].split("[Install]")[0]
    exec_line = [ln for ln in unit.splitlines() if ln.startswith("ExecStart=")][0]
    argv = exec_line[len("ExecStart="):].split()
    assert argv[0] == "/usr/bin/plim-sensor"
    binary = stage / argv[0].lstrip("/")
    assert binary.is_file() and (stage / "usr/bin/plim-detect").is_file()
    assert "EnvironmentFile=-/etc/default/plim-sensor" in unit
    assert "StateDirectory=plim-sensor" in unit and "RestartPreventExitStatus=2" in unit
    defaults = (stage / "etc/default/plim-sensor").read_text()
    assert "PLIM_SOURCE=libcamera" in defaults
    # systemd's expansion: ${VAR} one word, $VAR split at whitespace
    env = {"PLIM_SOURCE": "sim", "PLIM_LINK": "--tcp 127.0.0.1:0", "PLIM_ARGS": "--rate 50"}
    cmd = []
    for word in argv[1:]:
        if word.startswith("${"):
            cmd.append(env[word[2:-1]])
        elif word.startswith("$"):
            cmd += shlex.split(env[word[1:]])
        else:
            cmd.append(word.replace("/var/lib/plim-sensor", str(tmp_path)))
    sensor = Sensor(cmd)
    assert sensor.port
    assert sensor.stop() == 0
    assert any("frames, latency" in line for line in sensor.lines)
    # a second install keeps the settings the technician edited
    (stage / "etc/default/plim-sensor").write_text("PLIM_SOURCE=frames:/x\n")
    subprocess.run(["make", "-s", "install", f"DESTDIR={stage}", "PREFIX=/usr"], cwd=ROOT,
                   capture_output=True, text=True, timeout=300, check=True)
    assert (stage / "etc/default/plim-sensor").read_text() == "PLIM_SOURCE=frames:/x\n"
