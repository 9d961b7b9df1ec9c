"""The literal RTU frames of tests/modbus_frames.txt, byte for byte, against
the real plim-sensor over a socat pty pair (the C test
tests/firmware/test_board_mb.c replays the same file against the server
code in-process). Also pymodbus's own CRC over every literal, and a frame
sent whole, split by a silence, and garbled."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

serial = pytest.importorskip("serial")
from pymodbus.framer.rtu import FramerRTU  # noqa: E402

from sensor_harness import ROOT, PtyPair, Sensor, u32  # noqa: E402

FRAMES = ROOT / "tests" / "modbus_frames.txt"


def load_frames():
    out = []
    for line in FRAMES.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        name, req, arrow, rep = line.split()
        assert arrow == "->", line
        out.append((name, bytes.fromhex(req), None if rep == "-" else bytes.fromhex(rep)))
    return out


def crc_ok(frame: bytes) -> bool:
    return FramerRTU.compute_CRC(frame[:-2]).to_bytes(2, "big") == frame[-2:]


def test_every_literal_frame_carries_the_crc_pymodbus_computes():
    frames = load_frames()
    assert len(frames) >= 20
    for name, req, rep in frames:
        assert crc_ok(req) == (name != "bad_crc"), name
        if rep is not None:
            assert crc_ok(rep), name


def read_reply(port, quiet: float = 0.05, first: float = 0.5) -> bytes:
    """Bytes until `quiet` s of silence (at most `first` s for the first)."""
    port.timeout = first
    data = port.read(1)
    if not data:
        return b""
    port.timeout = quiet
    while True:
        more = port.read(256)
        if not more:
            return data
        data += more


@pytest.fixture
def rtu(tmp_path):
    pair = PtyPair(tmp_path)
    empty = tmp_path / "none.txt"
    empty.write_text("")
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--source", f"profiles:{empty}"])
    sensor.wait_for("ended")
    port = serial.Serial(pair.b, 19200, timeout=0.5)
    yield sensor, port
    port.close()
    sensor.stop()
    pair.close()


def test_the_sensor_answers_every_literal_frame_byte_for_byte(rtu):
    sensor, port = rtu
    for name, req, rep in load_frames():
        port.reset_input_buffer()
        port.write(req)
        got = read_reply(port, first=0.3 if rep is None else 0.5)
        assert got == (rep or b""), f"{name}: sent {req.hex()}, got {got.hex() or 'no reply'}"


def read_counter(port, addr: int) -> int:
    """A u32 counter register (bad_crc 24, framing_errors 33) over the wire."""
    body = bytes([1, 3, 0, addr, 0, 2])
    port.write(body + FramerRTU.compute_CRC(body).to_bytes(2, "big"))
    rep = read_reply(port)
    assert len(rep) == 9 and crc_ok(rep), rep.hex()
    return u32((rep[3] << 8) | rep[4], (rep[5] << 8) | rep[6])


def read_bad_crc(port) -> int:
    return read_counter(port, 24)


def test_a_frame_split_by_a_silence_is_dropped_and_counted_and_a_garbled_one_too(rtu):
    sensor, port = rtu
    body = bytes.fromhex("010300640004")
    req = body + FramerRTU.compute_CRC(body).to_bytes(2, "big")
    dropped = read_bad_crc(port) + read_counter(port, 33)
    # 20 ms is a silence at 19200 baud (t3.5 = 1.8 ms): two partial frames
    port.write(req[:3])
    time.sleep(0.02)
    port.write(req[3:])
    assert read_reply(port, first=0.3) == b"", "a frame split by a silence was answered"
    assert read_bad_crc(port) + read_counter(port, 33) == dropped + 2
    port.write(req)  # and whole, right after
    rep = read_reply(port)
    assert crc_ok(rep) and rep[:3] == b"\x01\x03\x08", rep.hex()
    before = read_bad_crc(port)
    for i in (2, 5, 7):
        bad = bytearray(req)
        bad[i] ^= 0x10
        port.write(bytes(bad))
        assert read_reply(port, first=0.3) == b"", f"garbled byte {i} was answered"
    assert read_bad_crc(port) == before + 3
