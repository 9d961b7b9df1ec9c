"""Write protection on the real plim-sensor, over Modbus TCP and RTU (socat):
--read-only and register write_lock refuse every write with exception 01
and change nothing, the position never moves; command unlock opens writes
until unlock_s pass; saves are at most one a second (exception 06)."""

from __future__ import annotations

import struct
import time

import pytest

from plim import registers as R
from sensor_harness import PtyPair, Sensor, rtu_client, s32, tcp_client, wait_frames

REG = R.BY_NAME
MAGIC = {n: c for c, n in REG["command"].names}
SIM = "sim:start_mm=500,amp_mm=0,cnr=100"  # standing still at 500 mm


def config(client):
    return client.read_holding_registers(100, count=21, device_id=1).registers


def position(client):
    w = client.read_holding_registers(0, count=3, device_id=1).registers
    return s32(w[0], w[1]), w[2]


def every_write(client):
    """(what, response) for one write of each kind the map has."""
    out = []
    for reg in R.REGISTERS:
        if reg.access == "r":
            continue
        value = reg.values[0] if reg.values else max(reg.min, 0)
        if reg.words == 1:
            out.append((f"06 {reg.name}", client.write_register(reg.addr, value, device_id=1)))
        else:
            out.append((f"16 {reg.name}", client.write_registers(
                reg.addr, [0] * (reg.words - 1) + [value], device_id=1)))
    out.append(("16 offset (moves the position)", client.write_registers(
        REG["offset"].addr, [0x0007, 0xA120], device_id=1)))   # +500 mm
    out.append(("16 the whole configuration", client.write_registers(
        100, config(client)[:19], device_id=1)))
    for name in ("save", "defaults", "preset"):
        out.append((f"command {name}", client.write_register(REG["command"].addr, MAGIC[name],
                                                             device_id=1)))
    return out


@pytest.fixture(params=["tcp", "rtu"])
def link(request, tmp_path):
    made = []

    def start(*extra):
        if request.param == "tcp":
            sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, *extra])
            client = tcp_client(sensor.port)
        else:
            pair = PtyPair(tmp_path)
            made.append(pair)
            sensor = Sensor(["--port", pair.a, "--parity", "N", "--source", SIM, *extra])
            client = rtu_client(pair.b)
        made.append((sensor, client))
        wait_frames(client, 3)
        return sensor, client

    yield start
    for m in reversed(made):
        if isinstance(m, tuple):
            m[1].close()
            m[0].stop()
        else:
            m.close()


def test_read_only_refuses_every_write_and_the_position_never_moves(link, tmp_path):
    sensor, client = link("--read-only", "--config", tmp_path / "c.cfg")
    before, pos = config(client), position(client)
    assert pos[1] & R.STATUS_READ_ONLY and pos[1] & R.STATUS_VALID
    for what, rsp in every_write(client):
        assert rsp.isError() and rsp.exception_code == 1, what
    assert config(client) == before
    now = position(client)
    assert abs(now[0] - pos[0]) < 50, (now, pos)  # standing still, not moved by 500 mm
    assert not (tmp_path / "c.cfg").exists()       # nothing saved


def test_write_lock_refuses_writes_until_unlock_and_locks_again(link, tmp_path):
    cfg = tmp_path / "c.cfg"
    sensor, client = link("--config", cfg)
    w = REG["write_lock"].addr
    assert not client.write_register(REG["unlock_s"].addr, 2, device_id=1).isError()
    assert not client.write_register(w, 1, device_id=1).isError()
    assert not client.write_register(REG["command"].addr, MAGIC["save"], device_id=1).isError()
    assert not client.write_register(REG["command"].addr, MAGIC["lock"], device_id=1).isError()
    before, pos = config(client), position(client)
    assert pos[1] & R.STATUS_LOCKED
    for what, rsp in every_write(client):
        assert rsp.isError() and rsp.exception_code == 1, what
    assert config(client) == before
    assert abs(position(client)[0] - pos[0]) < 50
    # unlock, alone, opens writes
    assert not client.write_register(REG["command"].addr, MAGIC["unlock"], device_id=1).isError()
    assert not position(client)[1] & R.STATUS_LOCKED
    assert not client.write_register(REG["hold_ms"].addr, 250, device_id=1).isError()
    # and unlock_s (2 s) after the last write it locks again by itself
    deadline = time.monotonic() + 10
    while not position(client)[1] & R.STATUS_LOCKED:
        assert time.monotonic() < deadline, "never locked again"
        time.sleep(0.1)
    rsp = client.write_register(REG["hold_ms"].addr, 999, device_id=1)
    assert rsp.isError() and rsp.exception_code == 1
    assert config(client)[REG["hold_ms"].addr - 100] == 250


def test_a_sensor_whose_saved_write_lock_is_on_starts_locked(tmp_path):
    cfg = tmp_path / "c.cfg"
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, "--config", cfg])
    client = tcp_client(sensor.port)
    try:
        assert not client.write_register(REG["write_lock"].addr, 1, device_id=1).isError()
        assert not client.write_register(REG["command"].addr, MAGIC["save"],
                                         device_id=1).isError()
    finally:
        client.close()
        sensor.stop()
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, "--config", cfg])
    client = tcp_client(sensor.port)
    try:
        sensor.wait_for("write_lock on: locked until command unlock")
        assert position(client)[1] & R.STATUS_LOCKED
        rsp = client.write_register(REG["hold_ms"].addr, 5, device_id=1)
        assert rsp.isError() and rsp.exception_code == 1
    finally:
        client.close()
        sensor.stop()


def test_saves_are_at_most_one_a_second(link, tmp_path):
    sensor, client = link("--config", tmp_path / "c.cfg")
    codes = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.5:
        rsp = client.write_register(REG["command"].addr, MAGIC["save"], device_id=1)
        codes.append(rsp.exception_code if rsp.isError() else 0)
    saves = codes.count(0)
    assert 1 <= saves <= 3, codes            # one a second at most, over 2.5 s
    assert set(codes) <= {0, 6} and codes.count(6) >= 5, codes  # the rest: busy


def test_every_function_code_gets_a_well_formed_exception_over_tcp():
    import socket

    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM])
    try:
        with socket.create_connection(("127.0.0.1", sensor.port), timeout=2) as s:
            for fc in [0x01, 0x07, 0x41, 0x7F, 0x80, 0x85, 0xC3, 0xFF]:
                s.sendall(struct.pack(">HHHBB", fc, 0, 2, 1, fc))
                rep = s.recv(64)
                assert rep[:2] == struct.pack(">H", fc) and rep[4:7] == b"\x00\x03\x01", rep.hex()
                assert rep[7] == (fc | 0x80) and rep[8] == 1, (hex(fc), rep.hex())
    finally:
        sensor.stop()
