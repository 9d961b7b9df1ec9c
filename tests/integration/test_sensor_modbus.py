"""The real plim-sensor against the real pymodbus client: Modbus RTU over a
socat pty pair and Modbus TCP on loopback (docs/conventions.md section 6,
docs/registers.md). Positions are checked against the simulated axis's
trajectory (plim.simaxis), from the frame number the sensor latches."""

from __future__ import annotations

import os
import random
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip("pymodbus")
from pymodbus.pdu.diag_message import ReturnQueryDataRequest  # noqa: E402

from plim import registers as R  # noqa: E402
from plim import simaxis  # noqa: E402
from plim.render import Scene, render_profile  # noqa: E402
from sensor_harness import (SENSOR, PtyPair, Sensor, rtu_client, s32, tcp_client, u32,  # noqa: E402
                            wait_frames)

REG = R.BY_NAME
SIM = "sim:n=1024,ppb=5,start_mm=2000,amp_mm=40,period_s=4,cnr=80"
RATE = 100.0


@pytest.fixture(params=["rtu", "tcp"])
def link(request, tmp_path):
    """(sensor, client, kind) for a sensor on the simulated axis."""
    started = []

    def start(source=SIM, extra=(), kind=request.param, baud=19200):
        if kind == "rtu":
            pair = PtyPair(tmp_path)
            sensor = Sensor(["--port", pair.a, "--parity", "N", "--baud", baud,
                             "--source", source, "--rate", RATE, *extra])
            client = rtu_client(pair.b, baud=baud)
            started.append((sensor, client, pair))
        else:
            sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", source, "--rate", RATE, *extra])
            client = tcp_client(sensor.port)
            started.append((sensor, client, None))
        if source.startswith("sim"):
            wait_frames(client)
        return sensor, client

    start.kind = request.param
    yield start
    for sensor, client, pair in started:
        client.close()
        assert sensor.stop() == 0, sensor.lines  # SIGTERM: an orderly stop
        if pair:
            pair.close()


def block(client, count=46, fc=3):
    r = (client.read_holding_registers if fc == 3 else client.read_input_registers)(
        0, count=count, device_id=1)
    assert not r.isError(), r
    return r.registers


def test_position_read_as_32_bits_follows_the_simulated_axis(link):
    sensor, client = link()
    params = simaxis.parse_spec(SIM.split(":", 1)[1])
    errs = []
    for _ in range(40):
        w = block(client)
        assert w[REG["status"].addr] & R.STATUS_VALID, hex(w[2])
        frame = u32(*w[11:13])
        truth_um = simaxis.true_position_mm(frame, RATE, params) * 1000.0
        errs.append(s32(w[0], w[1]) - truth_um)
        assert not w[2] & R.STATUS_REVERSE
        assert 490 <= w[REG["ppb"].addr] <= 510  # 5 px per bit, in 0.01 px
        assert w[REG["quality"].addr] > 50
        time.sleep(0.01)
    errs = np.abs(errs)
    # the unit is 1 um; the detector's error is about 0.01 bit = 10 um
    assert errs.max() < 50.0, errs.max()


def test_a_reversed_mounting_sets_the_reverse_bit_and_reads_the_same_axis(link):
    src = SIM + ",reverse=1"
    sensor, client = link(source=src)
    params = simaxis.parse_spec(src.split(":", 1)[1])
    w = block(client)
    assert w[2] & R.STATUS_VALID and w[2] & R.STATUS_REVERSE
    truth_um = simaxis.true_position_mm(u32(*w[11:13]), RATE, params) * 1000.0
    assert abs(s32(w[0], w[1]) - truth_um) < 50.0


def test_functions_03_and_04_read_the_same_map(link):
    sensor, client = link()
    a = client.read_holding_registers(100, count=21, device_id=1).registers
    b = client.read_input_registers(100, count=21, device_id=1).registers
    assert a == b
    assert a[0] == REG["slave"].default and a[REG["pitch"].addr - 100] == 1000
    assert block(client, 46, 4)[REG["map_version"].addr] == R.MAP_VERSION


def test_functions_06_and_16_write_and_a_32_bit_value_reads_back_high_word_first(link):
    sensor, client = link()
    assert not client.write_register(REG["hold_ms"].addr, 250, device_id=1).isError()
    off = -123456
    words = [(off >> 16) & 0xFFFF, off & 0xFFFF]
    assert not client.write_registers(REG["offset"].addr, words, device_id=1).isError()
    r = client.read_holding_registers(REG["offset"].addr, count=2, device_id=1).registers
    assert s32(*r) == off
    assert client.read_holding_registers(REG["hold_ms"].addr, count=1,
                                         device_id=1).registers == [250]
    # the offset moves the position by exactly that much (same frame: tape_um)
    w = block(client)
    assert s32(w[0], w[1]) == s32(*w[30:32]) + off
    assert w[2] & R.STATUS_UNSAVED


def test_function_08_echoes_17_reports_the_server_and_43_14_identifies_it(link):
    sensor, client = link()
    r = client.execute(False, ReturnQueryDataRequest(message=b"\xbe\xef", dev_id=1))
    assert not r.isError() and r.message == b"\xbe\xef"
    r = client.report_device_id(device_id=1)
    assert not r.isError() and b"plim-sensor" in r.identifier
    r = client.read_device_information(read_code=1, device_id=1)
    assert r.information[1] == b"PLIM-SENSOR"
    r = client.read_device_information(read_code=2, device_id=1)
    assert set(r.information) >= {0, 1, 2, 3, 4, 5}
    r = client.read_device_information(read_code=4, object_id=4, device_id=1)
    assert list(r.information) == [4]


def test_exceptions_01_02_03_and_a_refused_write_changes_nothing(link):
    sensor, client = link()
    assert client.read_coils(0, count=1, device_id=1).exception_code == 1
    assert client.read_holding_registers(R.MAP_SIZE - 1, count=2, device_id=1).exception_code == 2
    assert client.write_register(REG["quality"].addr, 1, device_id=1).exception_code == 2
    before = client.read_holding_registers(100, count=21, device_id=1).registers
    assert client.write_register(REG["hold_ms"].addr, 10001, device_id=1).exception_code == 3
    # one bad value in a multi-register write: none of it is applied
    vals = before[REG["hold_ms"].addr - 100:REG["integrity"].addr - 100 + 1]
    vals = list(vals)
    vals[0] = 500          # hold_ms: fine
    vals[2] = 99           # integrity at 116: out of 8..40 ... index 116-114 = 2
    assert client.write_registers(REG["hold_ms"].addr, vals, device_id=1).exception_code == 3
    assert client.write_register(REG["command"].addr, 0x1234, device_id=1).exception_code == 3
    assert client.read_holding_registers(100, count=21, device_id=1).registers == before
    w = block(client)
    assert not w[2] & R.STATUS_UNSAVED
    assert u32(*w[26:28]) == 6  # exception replies counted


def test_rtu_foreign_addresses_get_no_reply_and_broadcast_writes_are_applied_silently(tmp_path):
    pair = PtyPair(tmp_path)
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--slave", "7", "--source", SIM])
    try:
        client = rtu_client(pair.b, timeout=0.3)
        assert client.read_holding_registers(0, count=4, device_id=7).registers
        r = None
        try:
            r = client.read_holding_registers(0, count=4, device_id=8)
        except Exception:  # pymodbus raises on silence
            pass
        assert r is None or r.isError()
        time.sleep(0.15)  # the sensor waits up to 100 ms for slave 8's reply
        assert client.write_register(REG["hold_ms"].addr, 777, device_id=0,
                                     no_response_expected=True) is None
        time.sleep(0.05)
        assert client.read_holding_registers(REG["hold_ms"].addr, count=1,
                                             device_id=7).registers == [777]
        assert client.read_holding_registers(REG["active_slave"].addr, count=1,
                                             device_id=7).registers == [7]
        client.close()
    finally:
        sensor.stop()
        pair.close()


def test_config_set_save_restart_round_trip(tmp_path):
    cfg = tmp_path / "sensor.cfg"
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, "--config", cfg])
    client = tcp_client(sensor.port)
    status = block(client)[2]
    assert status & R.STATUS_CONFIG_LOST  # nothing saved yet: defaults
    writes = {"unit": 1, "hold_ms": 1500, "length_ppm": -250, "min_bits": 40, "direction": 1}
    for name, v in writes.items():
        assert not client.write_register(REG[name].addr, v & 0xFFFF, device_id=1).isError()
    assert block(client)[2] & R.STATUS_UNSAVED
    assert not client.write_register(REG["command"].addr, 0x5356, device_id=1).isError()
    status = block(client)[2]
    assert not status & R.STATUS_UNSAVED
    # a save does not clear config_lost: it stays set for the run, until a
    # start that loads a good file (below)
    assert status & R.STATUS_CONFIG_LOST
    client.close()
    sensor.stop()
    assert cfg.read_text().splitlines()[-1].startswith("crc32=")

    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, "--config", cfg])
    client = tcp_client(sensor.port)
    wait_frames(client)
    regs = client.read_holding_registers(100, count=21, device_id=1).registers
    for name, v in writes.items():
        got = regs[REG[name].addr - 100]
        assert (got - 65536 if REG[name].signed and got & 0x8000 else got) == v, name
    w = block(client)
    assert not w[2] & (R.STATUS_CONFIG_LOST | R.STATUS_UNSAVED)
    assert w[2] & R.STATUS_INVERTED
    # direction inverted, unit 0.01 mm, -250 ppm: position from the raw tape coordinate
    assert abs(s32(w[0], w[1]) - (-s32(*w[30:32]) * (1 - 250e-6) / 10.0)) <= 1
    # defaults, not saved: a restart brings the saved values back
    assert not client.write_register(REG["command"].addr, 0x4446, device_id=1).isError()
    assert client.read_holding_registers(REG["unit"].addr, count=1, device_id=1).registers == [0]
    client.close()
    sensor.stop()
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, "--config", cfg])
    client = tcp_client(sensor.port)
    assert client.read_holding_registers(REG["unit"].addr, count=1, device_id=1).registers == [1]
    client.close()
    sensor.stop()


def test_a_corrupt_configuration_file_is_reported_and_defaults_are_used(tmp_path):
    cfg = tmp_path / "sensor.cfg"
    cfg.write_text("hold_ms=500\ncrc32=00000000\n")
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, "--config", cfg])
    client = tcp_client(sensor.port)
    w = block(client)
    assert w[2] & R.STATUS_CONFIG_LOST
    assert client.read_holding_registers(REG["hold_ms"].addr, count=1, device_id=1).registers == [0]
    client.close()
    sensor.stop()
    assert any("corrupt" in line for line in sensor.lines), sensor.lines


def test_kill_9_during_save_leaves_the_old_or_the_new_configuration(tmp_path):
    """Many times: a client writes hold_ms = k and saves, again and again,
    while the sensor is killed with SIGKILL at a random moment; the sensor
    restarted on the same file must come up with a good file holding the last
    acknowledged value or the one in flight."""
    cfg = tmp_path / "sensor.cfg"
    rng = random.Random(20261214)
    acked = None
    k = 0
    for trial in range(30):
        sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "profiles:/dev/null",
                         "--config", cfg])
        client = tcp_client(sensor.port, timeout=0.5)
        if trial:
            w = block(client)
            assert not w[2] & R.STATUS_CONFIG_LOST, (trial, sensor.lines)
            got = client.read_holding_registers(REG["hold_ms"].addr, count=1,
                                                device_id=1).registers[0]
            assert got in (acked, k), (trial, got, acked, k)
        deadline = time.monotonic() + rng.uniform(0.005, 0.12)
        try:
            while True:
                k = (k + 1) % 10000
                client.write_register(REG["hold_ms"].addr, k, device_id=1)
                if time.monotonic() > deadline:
                    sensor.kill()  # while the save below is in flight, or about to be
                r = client.write_register(REG["command"].addr, 0x5356, device_id=1)
                if r.isError():
                    break
                acked = k
        except Exception:
            pass  # the connection died with the sensor
        sensor.kill()
        client.close()
    assert acked is not None


def test_10000_polls_without_a_miss(link):
    # 115200 baud: the client keeps the 3.5-character silence between frames
    sensor, client = link(baud=115200)
    misses = 0
    last_frame = -1
    t0 = time.monotonic()
    for _ in range(10000):
        r = client.read_holding_registers(0, count=13, device_id=1)
        if r.isError() or len(r.registers) != 13:
            misses += 1
            continue
        frame = u32(*r.registers[11:13])
        assert frame >= last_frame
        last_frame = frame
    dt = time.monotonic() - t0
    assert misses == 0
    w = block(client)
    assert u32(*w[28:30]) >= 10000  # requests counted
    assert u32(*w[24:26]) == 0      # no bad CRC on a clean line
    print(f"10000 polls in {dt:.1f} s")


def test_profiles_from_a_file_keep_serving_the_last_result(tmp_path):
    scenes = [Scene(n=1024, ppb=5.0, position_bits=p) for p in (20000.25, 30000.5)]
    lines = [" ".join(map(str, render_profile(s, np.random.default_rng(1)))) for s in scenes]
    f = tmp_path / "p.txt"
    f.write_text("# two profiles\n" + "\n".join(lines) + "\nnot a profile\n" + lines[1] + "\n")
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"profiles:{f}", "--rate", "200"])
    sensor.wait_for("ended")
    client = tcp_client(sensor.port)
    w = block(client)
    assert w[2] & R.STATUS_VALID and w[2] & R.STATUS_SOURCE_ENDED
    assert abs(s32(w[0], w[1]) - 30000.5 * 1000) < 20
    assert u32(*w[11:13]) == 3 and u32(*w[20:22]) == 4 and u32(*w[22:24]) == 3
    client.close()
    sensor.stop()
    assert any("line 4" in line and "sample 1" in line for line in sensor.lines), sensor.lines


def test_a_profile_line_with_a_nul_byte_is_a_bad_frame_not_a_shorter_profile(tmp_path):
    scene = Scene(n=1024, ppb=5.0, position_bits=20000.25)
    line = " ".join(map(str, render_profile(scene, np.random.default_rng(1))))
    cut = line.index(" ", len(line) * 3 // 4)
    f = tmp_path / "p.txt"
    f.write_bytes((line[:cut] + "\0" + line[cut:] + "\n").encode())
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"profiles:{f}", "--rate", "200"])
    try:
        sensor.wait_for("ended")
        client = tcp_client(sensor.port)
        w = block(client)
        client.close()
        assert not w[2] & R.STATUS_VALID and w[2] & R.STATUS_BAD_FRAME
        assert w[17] == R.BY_NAME["error_code"].names[8][0]  # bad_input
        sensor.wait_for(rf"line 1: byte {cut + 1} is a control character \(0x00\)")
    finally:
        sensor.stop()


def test_missing_serial_device_or_source_exits_1_naming_it_and_bad_options_exit_2(tmp_path):
    r = subprocess.run([SENSOR, "--port", "/dev/ttyNOPE9", "--source", SIM],
                       capture_output=True, text=True, timeout=10)
    assert r.returncode == 1 and "/dev/ttyNOPE9" in r.stderr
    r = subprocess.run([SENSOR, "--tcp", "127.0.0.1:0", "--source", "profiles:/nope/x"],
                       capture_output=True, text=True, timeout=10)
    assert r.returncode == 1 and "/nope/x" in r.stderr
    # no camera on this machine: a clear message, exit 1 (it may come later); a build
    # without the libcamera source: exit 2 with the usage (it never will)
    r = subprocess.run([SENSOR, "--tcp", "127.0.0.1:0", "--source", "libcamera"],
                       capture_output=True, text=True, timeout=30)
    assert "libcamera" in r.stderr and "camera" in r.stderr.split(":", 2)[-1]
    if "this build has no libcamera source" in r.stderr:
        assert r.returncode == 2 and "usage" in r.stderr
    else:
        assert r.returncode == 1 and "usage" not in r.stderr
    for bad in (["--baud", "12345"], ["--parity", "X"], ["--slave", "300"], ["--rate", "0"],
                ["--rs485", "sideways"], ["--port", "/dev/null"], ["--rtu-slack-us", "-1"],
                ["--frobnicate"], []):
        r = subprocess.run([SENSOR, "--tcp", "127.0.0.1:0", "--source", SIM, *bad]
                           if bad else [SENSOR], capture_output=True, text=True, timeout=10)
        assert r.returncode == 2 and "usage" in r.stderr, (bad, r.stderr)
    # a tape the firmware does not hold is refused as a pair, naming both
    r = subprocess.run([SENSOR, "--tcp", "127.0.0.1:0", "--source", SIM, "--degree", "20",
                        "--id", "1"], capture_output=True, text=True, timeout=10)
    assert r.returncode == 2 and "tape_degree 20 with tape_id 1" in r.stderr
    # values that can never work exit 2 with the usage, so that a service manager
    # does not restart on them forever
    for args, needle in ((["--tcp", "127.0.0.1:0", "--source", "sim:ppb=20"], "ppb"),
                         (["--tcp", "127.0.0.1:0", "--source", "sim:foo=1"], "unknown key 'foo'"),
                         (["--tcp", "127.0.0.1:0", "--source", "bogus:x"], "unknown source"),
                         (["--tcp", "127.0.0.1:0", "--source", "profiles:"], "needs a path"),
                         (["--tcp", "1502", "--source", SIM], "--tcp '1502'"),
                         (["--tcp", "127.0.0.1:99999", "--source", SIM], "--tcp '127.0.0.1:99999'"),
                         (["--tcp", "no-such-host.invalid:1502", "--source", SIM],
                          "no-such-host.invalid")):
        r = subprocess.run([SENSOR, *args], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and needle in r.stderr and "usage" in r.stderr, (args, r.stderr)


def test_tcp_requests_of_the_wrong_length_change_nothing_and_other_protocols_are_closed():
    import socket
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "profiles:/dev/null"])
    try:
        s = socket.create_connection(("127.0.0.1", sensor.port), timeout=2)

        def ask(adu: bytes) -> bytes:
            s.sendall(adu)
            return s.recv(260)

        read = bytes.fromhex("000100000006 01 03 0072 0001".replace(" ", ""))
        assert ask(read).hex() == "00010000000501030200" + "00"
        # function 06 with two bytes too many (MBAP length 8): exception 03, unchanged
        bad = bytes.fromhex("000200000008 01 06 0072 00fa 0000".replace(" ", ""))
        assert ask(bad).hex() == "000200000003018603"
        assert ask(read).hex() == "00010000000501030200" + "00"
        s.close()
        # a protocol identifier other than 0 is not Modbus: the connection closes
        s = socket.create_connection(("127.0.0.1", sensor.port), timeout=2)
        s.sendall(bytes.fromhex("000300010006010300720001"))
        assert s.recv(260) == b""
        s.close()
    finally:
        assert sensor.stop() == 0


def test_degree_and_id_options_set_the_tape_pair():
    for args, pair in ((["--id", "3"], [16, 3]), (["--degree", "20"], [20, 0]),
                       (["--degree", "16", "--id", "5"], [16, 5])):
        sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "profiles:/dev/null", *args])
        try:
            c = tcp_client(sensor.port)
            assert c.read_holding_registers(REG["tape_degree"].addr, count=2,
                                            device_id=1).registers == pair, args
            c.close()
        finally:
            sensor.stop()
