"""plim-sensor's measurement registers beyond position: camera frames
(lateral offset, angle), hold time, velocity, preset, unit and length
correction, and the host tools (plim read / config / scan) against the real
sensor."""

from __future__ import annotations

import json
import re
import math
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip("pymodbus")

from plim import registers as R  # noqa: E402
from plim import simaxis  # noqa: E402
from plim.render import Scene, render_profile  # noqa: E402
from sensor_harness import (ROOT, PtyPair, Sensor, rtu_client, s32, tcp_client, u32,  # noqa: E402
                            wait_frames)

REG = R.BY_NAME
PLIM = ROOT / ".venv" / "bin" / "plim"


def block(client):
    r = client.read_holding_registers(0, count=46, device_id=1)
    assert not r.isError(), r
    return r.registers


def profile_line(pos_bits, **kw):
    s = Scene(n=1024, ppb=5.0, position_bits=pos_bits, **kw)
    return " ".join(map(str, render_profile(s, np.random.default_rng(3))))


def test_frames_give_position_lateral_offset_and_angle(tmp_path):
    out = tmp_path / "frames"
    subprocess.run([PLIM, "render", "--frames", "-o", out, "--count", "3", "--seed", "11",
                    "--nominal", "--width", "1024", "--height", "120", "--lateral-px", "12",
                    "--angle-deg", "1.5"], check=True, capture_output=True)
    truth = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"frames:{out}", "--rate", "20"])
    client = tcp_client(sensor.port)
    try:
        seen = 0
        for _ in range(6):
            w = block(client)
            if not u32(*w[20:22]):
                time.sleep(0.05)
                continue
            assert w[2] & R.STATUS_VALID, hex(w[2])
            t = truth[u32(*w[11:13]) % 3]
            assert abs(s32(w[0], w[1]) - t["position_mm"] * 1000) < 50
            lateral = (w[REG["lateral"].addr] ^ 0x8000) - 0x8000
            angle = (w[REG["angle"].addr] ^ 0x8000) - 0x8000
            assert abs(lateral / 10 - t["lateral_px"]) < 1.0, (lateral, t["lateral_px"])
            assert abs(angle / 100 - t["angle_deg"]) < 0.2, (angle, t["angle_deg"])
            seen += 1
            time.sleep(0.06)
        assert seen >= 3
    finally:
        client.close()
        sensor.stop()


def test_hold_time_keeps_the_last_valid_position_then_reports_invalid(tmp_path):
    f = tmp_path / "p.txt"
    flat = " ".join(["20000"] * 1024)
    f.write_text(profile_line(25000.5) + "\n" + "\n".join([flat] * 12) + "\n")
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"profiles:{f}", "--rate", "4"])
    client = tcp_client(sensor.port)
    try:
        assert not client.write_register(REG["hold_ms"].addr, 1000, device_id=1).isError()
        deadline = time.monotonic() + 3
        while u32(*block(client)[20:22]) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
        w = block(client)  # frame 1 or 2: no tape, within 1 s of frame 0
        assert w[2] & R.STATUS_VALID and w[2] & R.STATUS_HELD and w[2] & R.STATUS_NO_TAPE
        assert abs(s32(w[0], w[1]) - 25000500) < 20
        assert u32(*w[11:13]) == 0                  # the held frame's number
        assert w[REG["error_code"].addr] == 6       # the last frame: flat
        time.sleep(1.2)
        w = block(client)
        assert not w[2] & R.STATUS_VALID and not w[2] & R.STATUS_HELD
        assert s32(w[0], w[1]) == -(1 << 31)
        assert w[REG["quality"].addr] == 0
    finally:
        client.close()
        sensor.stop()


def test_velocity_follows_the_simulated_axis():
    src = "n=1024,ppb=5,start_mm=3000,amp_mm=40,period_s=4,cnr=200"
    params = simaxis.parse_spec(src)
    rate = 100.0
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"sim:{src}", "--rate", rate])
    client = tcp_client(sensor.port)
    wait_frames(client)
    try:
        errs = []
        while u32(*block(client)[22:24]) < 2:  # two valid frames make a velocity
            time.sleep(0.01)
        for _ in range(30):
            w = block(client)
            frame = u32(*w[11:13])
            t_mid = (frame - 0.5) / rate  # between the two frames it comes from
            v_true = params["amp_mm"] * 2 * math.pi / params["period_s"] * math.cos(
                2 * math.pi * t_mid / params["period_s"])
            errs.append(s32(*w[7:9]) / 1000.0 - v_true)  # um/s -> mm/s
            time.sleep(0.03)
        assert max(abs(e) for e in errs) < 3.0, errs  # mm/s; 63 mm/s at the peak
    finally:
        client.close()
        sensor.stop()


def test_preset_unit_and_length_correction_act_on_the_position(tmp_path):
    f = tmp_path / "p.txt"
    f.write_text(profile_line(40000.25) + "\n")
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"profiles:{f}"])
    sensor.wait_for("ended")
    client = tcp_client(sensor.port)
    try:
        w = block(client)
        tape_um = s32(*w[30:32])
        assert abs(tape_um - 40000250) < 20
        preset = 1234567
        client.write_registers(REG["preset"].addr, [preset >> 16, preset & 0xFFFF], device_id=1)
        assert not client.write_register(REG["command"].addr, 0x5052, device_id=1).isError()
        w = block(client)
        assert abs(s32(w[0], w[1]) - preset) <= 1
        off = s32(*client.read_holding_registers(REG["offset"].addr, count=2,
                                                 device_id=1).registers)
        assert abs(off - (preset - tape_um)) <= 1
        client.write_register(REG["unit"].addr, 2, device_id=1)            # 0.1 mm
        client.write_register(REG["length_ppm"].addr, 1000, device_id=1)   # +0.1 %
        w = block(client)
        assert abs(s32(w[0], w[1]) - (tape_um * 1.001 + off) / 100) <= 1
    finally:
        client.close()
        sensor.stop()


def test_preset_without_a_valid_reading_gets_exception_04_and_changes_nothing():
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "profiles:/dev/null"])
    client = tcp_client(sensor.port)
    try:
        before = client.read_holding_registers(100, count=21, device_id=1).registers
        r = client.write_register(REG["command"].addr, 0x5052, device_id=1)
        assert r.isError() and r.exception_code == 4
        assert client.read_holding_registers(100, count=21, device_id=1).registers == before
    finally:
        client.close()
        sensor.stop()


def test_host_tools_read_configure_and_scan_the_real_sensor(tmp_path):
    pair = PtyPair(tmp_path)
    cfg = tmp_path / "s.cfg"
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--slave", "5", "--source",
                     "sim:start_mm=500,amp_mm=10", "--config", cfg])
    line = ["--parity", "N", "--slave", "5", "--timeout", "0.5"]
    sensor.wait_for("Modbus RTU on")
    time.sleep(0.2)  # the first frames (the simulated axis runs at 100 frames/s)
    try:
        r = subprocess.run([PLIM, "read", pair.b, *line], capture_output=True, text=True,
                           timeout=30)
        assert r.returncode == 0, r.stderr
        reading = json.loads(r.stdout)
        assert reading["valid"] and 489 < reading["position"] < 511
        r = subprocess.run([PLIM, "config", "set", pair.b, *line, "hold_ms=300", "unit=1"],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 0, r.stderr
        r = subprocess.run([PLIM, "config", "set", pair.b, *line, "hold_ms=20000"],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and "hold_ms" in r.stderr
        r = subprocess.run([PLIM, "config", "save", pair.b, *line], capture_output=True,
                           text=True, timeout=30)
        assert r.returncode == 0, r.stderr
        assert "hold_ms=300" in cfg.read_text()
        r = subprocess.run([PLIM, "config", "get", pair.b, "hold_ms", "unit", *line],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 0 and "hold_ms=300" in r.stdout, r.stdout
        r = subprocess.run([PLIM, "read", pair.b, "--parity", "N", "--slave", "6",
                            "--timeout", "0.3"], capture_output=True, text=True, timeout=30)
        assert r.returncode == 1 and "no reply" in r.stderr
        # at once after a request for another slave, with the default timeout
        r = subprocess.run([PLIM, "scan", pair.b, "--baud", "19200", "--slaves", "4-6"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, (r.stdout, r.stderr)
        assert r.stdout.split() == ["slave=5", "baud=19200", "parity=N", "stop=1",
                                    f"map_version={R.MAP_VERSION}"], r.stdout
    finally:
        sensor.stop()
        pair.close()


def test_loop_reads_a_profile_file_again_and_again(tmp_path):
    f = tmp_path / "p.txt"
    f.write_text(profile_line(1000.5) + "\n" + profile_line(2000.5) + "\n")
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"profiles:{f}", "--loop",
                     "--rate", "200"])
    client = tcp_client(sensor.port)
    try:
        wait_frames(client, 10)
        w = block(client)
        assert not w[2] & R.STATUS_SOURCE_ENDED and u32(*w[22:24]) >= 10
        assert abs(s32(w[0], w[1]) - (1000500 if u32(*w[11:13]) % 2 == 0 else 2000500)) < 20
    finally:
        client.close()
        sensor.stop()


def test_monitor_scales_every_row_by_the_unit_latched_with_it(tmp_path):
    """A unit changed while plim monitor runs: every row still shows the
    position in mm (the unit comes with each block, not from a read at start)."""
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "sim:start_mm=500,amp_mm=10"])
    client = tcp_client(sensor.port)
    mon = subprocess.Popen([PLIM, "monitor", f"tcp:127.0.0.1:{sensor.port}", "--count", "40",
                            "--interval", "0.02"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    try:
        wait_frames(client, 1)
        rows = []
        for line in mon.stdout:  # wait for the first rows, then change the unit
            if re.match(r"\d\d:\d\d:\d\d\.\d{3} ", line):
                rows.append(line.split())
                if len(rows) == 5:
                    assert not client.write_register(R.BY_NAME["unit"].addr, 3,
                                                     device_id=1).isError()
        assert mon.wait(timeout=30) == 0, mon.stderr.read()
        assert len(rows) == 40
        positions = [float(r[1]) for r in rows]
        assert all(489 < p < 511 for p in positions), positions
        assert any(p == int(p) for p in positions[10:])  # 1 mm counts after the change
    finally:
        if mon.poll() is None:
            mon.kill()
        client.close()
        sensor.stop()


def test_config_get_set_dump_and_load_round_trip_on_the_real_sensor(tmp_path):
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "sim"])
    target = f"tcp:127.0.0.1:{sensor.port}"

    def plim(*args):
        return subprocess.run([PLIM, *args], capture_output=True, text=True, timeout=30)

    try:
        r = plim("config", "set", target, "hold_ms=120", "baud=57600", "parity=odd",
                 "offset=-2500", "unit=0.01mm", "length_ppm=-150")
        assert r.returncode == 0, r.stderr
        got = plim("config", "get", target)
        assert got.returncode == 0 and "baud=57600" in got.stdout.split()
        r = plim("config", "defaults", target)
        assert r.returncode == 0
        r = plim("config", "set", target, *got.stdout.split())  # what get printed, set takes
        assert r.returncode == 0, r.stderr
        assert plim("config", "get", target).stdout == got.stdout
        backup = tmp_path / "backup.cfg"
        assert plim("config", "dump", target, str(backup)).returncode == 0
        assert plim("config", "defaults", target).returncode == 0
        r = plim("config", "load", target, str(backup))
        assert r.returncode == 0, r.stderr
        assert plim("config", "get", target).stdout == got.stdout
        # a file the sensor refuses as a whole (a tape it does not hold): nothing changes
        bad = tmp_path / "bad.cfg"
        bad.write_text(backup.read_text().replace("tape_degree=16", "tape_degree=20")
                       .replace("tape_id=0", "tape_id=1").replace("hold_ms=120", "hold_ms=999"))
        r = plim("config", "load", target, str(bad))
        assert r.returncode == 1 and "exception 03" in r.stderr, r.stderr
        assert plim("config", "get", target).stdout == got.stdout
    finally:
        sensor.stop()
