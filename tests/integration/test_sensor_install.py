"""make install stages the sensor as a systemd service: the binaries, the
unit (ExecStart pointing at the installed binary), the settings file; the
unit's command line, with the settings file's variables, starts a sensor."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

from sensor_harness import ROOT, Sensor


def test_make_install_stages_a_service_whose_command_line_starts_the_sensor(tmp_path):
    stage = tmp_path / "stage"
    r = subprocess.run(["make", "-s", "install", f"DESTDIR={stage}", "PREFIX=/usr"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    unit = (stage / "etc/systemd/system/plim-sensor.service").read_text()
    assert not re.search(r"@[A-Z]+@", unit)  # every placeholder filled in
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


def test_the_service_runs_unprivileged_with_one_writable_place(tmp_path):
    stage = tmp_path / "stage"
    r = subprocess.run(["make", "-s", "install", f"DESTDIR={stage}", "PREFIX=/usr"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    unit_path = stage / "etc/systemd/system/plim-sensor.service"
    unit = unit_path.read_text()
    settings = {ln.split("=", 1)[0]: ln.split("=", 1)[1] for ln in unit.splitlines()
                if "=" in ln and not ln.startswith("#")}
    assert settings["DynamicUser"] == "yes"                 # never root
    assert settings["SupplementaryGroups"] == "dialout video"  # the serial port, the camera
    assert settings["ProtectSystem"] == "strict" and settings["StateDirectory"] == "plim-sensor"
    assert settings["CapabilityBoundingSet"] == "CAP_NET_BIND_SERVICE"  # port 502, nothing else
    assert settings["NoNewPrivileges"] == "yes"
    analyze = shutil.which("systemd-analyze")
    if analyze:  # systemd's own measure of what the service could still do
        r = subprocess.run([analyze, "security", "--offline=yes", str(unit_path)],
                           capture_output=True, text=True, timeout=60)
        m = re.search(r"Overall exposure level for plim-sensor.service: ([\d.]+)", r.stdout)
        assert m and float(m.group(1)) <= 3.0, r.stdout[-2000:]
    # the sensor itself needs no root: as nobody, it serves and saves in a
    # directory of its own
    import tempfile
    state = Path(tempfile.mkdtemp(prefix="plim-state-", dir="/tmp"))  # reachable by nobody
    os.chown(state, 65534, 65534)
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "sim", "--config",
                     state / "config.txt"],
                    prefix=["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"])
    try:
        import socket
        import struct
        with socket.create_connection(("127.0.0.1", sensor.port), timeout=2) as s:
            s.sendall(struct.pack(">HHHBBHH", 1, 0, 6, 1, 6, 120, 0x5356))  # command save
            assert s.recv(12)[7] == 6
        st = (state / "config.txt").stat()
        assert (st.st_uid, st.st_gid) == (65534, 65534)
    finally:
        sensor.stop()
        shutil.rmtree(state, ignore_errors=True)
