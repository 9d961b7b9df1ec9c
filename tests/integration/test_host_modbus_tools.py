"""The plim Modbus subcommands (read, monitor, config, scan, identify) in-process
against a fake sensor: a pymodbus TCP server on 127.0.0.1 holding the whole
register map (MAP_SIZE registers) with a known measurement block, plus an RTU
responder on a pseudo-terminal. This pins down the client side only; the tests
against the real plim-sensor are elsewhere."""

import asyncio
import json
import os
import re
import socket
import threading
import time

import pytest

pytest.importorskip("pymodbus")

from pymodbus import ModbusDeviceIdentification  # noqa: E402
from pymodbus.constants import ExcCodes  # noqa: E402
from pymodbus.pdu.other_message import ReportDeviceIdRequest, ReportDeviceIdResponse  # noqa: E402
from pymodbus.server import ModbusTcpServer  # noqa: E402
from pymodbus.simulator import SimData, SimDevice  # noqa: E402
from pymodbus.simulator.simutils import DataType  # noqa: E402

from plim import cli  # noqa: E402
from plim import modbus as mb  # noqa: E402
from plim.registers import (BY_NAME, MAP_SIZE, MAP_VERSION, REGISTERS,  # noqa: E402
                            STATUS_UNSAVED, STATUS_VALID)

#: The known measurement block (raw values) the fake sensor serves.
BLOCK = dict(position=123456, status=STATUS_VALID | STATUS_UNSAVED, quality=87, bits=40,
             errors=1, ppb=620, velocity=-2500, lateral=-15, angle=-123, frame=70000,
             timestamp=(1 << 40) + 5, error_code=0, latency=1234, age=12, frames=100000,
             valid_frames=99999, bad_crc=0, exceptions=2, requests=65537, tape_um=123456,
             map_version=MAP_VERSION, firmware_version=0x0102, active_slave=1, active_baud=0,
             active_parity=2, active_stop=1)

#: Function 17 as libmodbus answers it: server ID 0xB4, run indicator 0xFF, "LMB" + version.
LIBMODBUS_SERVER_ID = b"\xb4\xffLMB3.1.10"


def map_words(values):
    """All MAP_SIZE registers: the configuration defaults, then VALUES (raw, by name)."""
    words = [0] * MAP_SIZE
    raw = {r.name: r.default for r in REGISTERS if r.access == "rw"}
    raw.update(values)
    for name, value in raw.items():
        reg = BY_NAME[name]
        words[reg.addr:reg.addr + reg.words] = mb.encode(name, value)
    return words


def _reg_at(addr):
    for r in REGISTERS:
        if r.addr <= addr < r.addr + r.words:
            return r
    return None


class _LibmodbusServerIdResponse(ReportDeviceIdResponse):
    def encode(self):  # pymodbus before 3.16
        return bytes([len(LIBMODBUS_SERVER_ID)]) + LIBMODBUS_SERVER_ID

    def x_encode(self):  # pymodbus 3.16
        return self.encode()


class _LibmodbusServerIdRequest(ReportDeviceIdRequest):
    async def datastore_update(self, context, device_id):
        return _LibmodbusServerIdResponse(dev_id=device_id, transaction_id=self.transaction_id)


class FakeSensor:
    """The register map behind a pymodbus 3.16 TCP server (slave 1), with the
    sensor's write rules done in a SimDevice action: writes outside rw/w
    registers get exception 02, values outside the map's range 03, a tape
    pair the "firmware" does not hold (degree 7 has IDs 0..17) 03, command
    preset without a valid reading 04. Slave 2 is another device whose
    registers from 40 on do not exist (exception 02)."""

    def __init__(self, **block):
        self.writes = []          # (function code, address, values), as they arrive
        self._pending = {}        # address -> word, applied at the next request
        self._lock = threading.Lock()
        words = map_words({**BLOCK, **block})
        sensor = SimDevice(id=1, simdata=[SimData(0, values=words, datatype=DataType.REGISTERS)],
                           action=self._action)
        other = SimDevice(id=2, simdata=[SimData(0, values=[7] * 40, datatype=DataType.REGISTERS)])
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=([sensor, other],), daemon=True)
        self._thread.start()
        assert self._ready.wait(5), "fake sensor did not start"
        self.target = f"tcp:127.0.0.1:{self.port}"

    def _run(self, devices):
        self.loop = asyncio.new_event_loop()

        async def serve():
            self.server = ModbusTcpServer(
                devices, address=("127.0.0.1", 0), custom_pdu=[_LibmodbusServerIdRequest],
                identity=ModbusDeviceIdentification(info_name={
                    "VendorName": "PLIM project", "ProductCode": "plim-sensor",
                    "MajorMinorRevision": "1.2", "ProductName": "PLIM linear encoder"}))
            await self.server.serve_forever(background=True)
            self.port = self.server.transport.sockets[0].getsockname()[1]
            self._ready.set()
            await self.server.serving

        self.loop.run_until_complete(serve())

    def stop(self):
        asyncio.run_coroutine_threadsafe(self.server.shutdown(), self.loop).result(5)
        self._thread.join(5)

    def poke(self, name, value):
        """Set register NAME (raw) before the next request is served."""
        reg = BY_NAME[name]
        with self._lock:
            for i, w in enumerate(mb.encode(name, value)):
                self._pending[reg.addr + i] = w

    async def _action(self, fc, start, address, count, regs, values):
        with self._lock:
            for addr, w in self._pending.items():
                regs[addr - start] = w
            self._pending.clear()
        if not values:
            return None
        self.writes.append((fc, address, list(values)))
        new = {}
        for i, w in enumerate(values):
            reg = _reg_at(address + i)
            if reg is None or reg.access == "r":
                return ExcCodes.ILLEGAL_ADDRESS
            new[address + i] = w
        def cur(name):  # the value after this write
            reg = BY_NAME[name]
            return mb.decode(name, [new.get(a, regs[a - start])
                                    for a in range(reg.addr, reg.addr + reg.words)])

        for reg in {_reg_at(a) for a in new}:
            v = cur(reg.name)
            if (reg.values and v not in reg.values) or (
                    reg.min is not None and not reg.min <= v <= reg.max):
                return ExcCodes.ILLEGAL_VALUE
        if cur("tape_degree") == 7 and cur("tape_id") > 17:
            return ExcCodes.ILLEGAL_VALUE
        if BY_NAME["command"].addr in new:
            magic = dict((n, c) for c, n in BY_NAME["command"].names)
            if cur("command") == magic["preset"]:
                if not cur("status") & STATUS_VALID:
                    return ExcCodes.DEVICE_FAILURE
                offset = cur("preset") - (cur("position") - cur("offset"))
                a = BY_NAME["offset"].addr
                regs[a - start:a - start + 2] = mb.encode("offset", offset)
            self._pending[BY_NAME["command"].addr] = 0   # the command register reads 0
        if BY_NAME["unit"].addr in new:  # the block's unit follows, as on the sensor
            self._pending[BY_NAME["position_unit"].addr] = cur("unit")
        return None


@pytest.fixture
def fake():
    f = FakeSensor()
    yield f
    f.stop()


def run(capsys, argv):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------ read


def test_read_prints_one_json_line_in_host_units(fake, capsys):
    code, out, err = run(capsys, ["read", fake.target, "--timeout", "2"])
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 1
    r = json.loads(lines[0])
    assert r["position"] == 123.456 and r["unit"] == "0.001mm"
    assert r["status"] == ["valid", "unsaved"] and r["valid"] is True
    assert (r["quality"], r["bits"], r["errors"], r["ppb"]) == (87, 40, 1, 6.2)
    assert (r["velocity"], r["lateral"], r["angle"]) == (-2.5, -1.5, -1.23)
    assert (r["frame"], r["timestamp"], r["requests"]) == (70000, (1 << 40) + 5, 65537)
    assert r["map_version"] == MAP_VERSION and r["firmware_version"] == "1.2"
    assert err == ""


def test_read_scales_position_by_the_unit_in_the_block(fake, capsys):
    fake.poke("position_unit", 1)  # 0.01 mm
    fake.poke("unit", 3)           # not what the block was latched with: the block wins
    code, out, _ = run(capsys, ["read", fake.target])
    r = json.loads(out)
    assert code == 0 and r["position"] == 1234.56 and r["velocity"] == -25.0
    assert r["unit"] == "0.01mm"
    assert [fc for fc, _, _ in fake.writes] == []


def test_read_of_an_invalid_reading_gives_null_position(fake, capsys):
    fake.poke("position", mb.INVALID_POSITION)
    fake.poke("status", 1 << 3)  # no_tape
    code, out, _ = run(capsys, ["read", fake.target])
    r = json.loads(out)
    assert code == 0 and r["position"] is None and r["valid"] is False
    assert r["status"] == ["no_tape"]


def test_sensor_reads_the_block_in_one_request_of_46_registers(fake):
    seen = []
    with mb.connect(fake.target, timeout=2) as s:
        s._client.transaction.trace_pdu = lambda sending, pdu: (
            seen.append((pdu.function_code, pdu.address, pdu.count)) if sending else None) or pdu
        s.read()
        s.read()
    assert seen == [(3, 0, 46), (3, 0, 46)]   # one block per read: it carries its unit


# ------------------------------------------------------------------ monitor


def test_monitor_prints_a_bounded_table_and_explains_a_missing_display(fake, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    code, out, err = run(capsys, ["monitor", fake.target, "--count", "3", "--interval", "0.02",
                                  "--plot"])
    assert code == 0
    assert ("--plot: no display (DISPLAY and WAYLAND_DISPLAY are not set); "
            "showing the table only") in err
    lines = out.splitlines()
    assert lines[0] == f"# {fake.target}, slave 1"
    assert lines[1].split() == ["time", "position_mm", "q%", "status", "bits", "err", "ppb_px",
                                "frame"]
    rows = [l.split() for l in lines[2:]]
    assert len(rows) == 3
    for r in rows:
        assert r[1:] == ["123.456", "87", "valid,unsaved", "40", "1", "6.20", "70000"]


# ------------------------------------------------------------------ config


def test_config_get_prints_every_configuration_register_as_set_takes_it(fake, capsys):
    code, out, _ = run(capsys, ["config", "get", fake.target])
    assert code == 0
    lines = out.splitlines()
    assert [l.split("=")[0] for l in lines] == [r.name for r in REGISTERS if r.access == "rw"]
    for line in ("slave=1", "baud=19200", "parity=even", "unit=0.001mm", "offset=0",
                 "hold_ms=0", "pitch=1000", "length_ppm=0", "direction=normal", "integrity=14"):
        assert line in lines
    # ... and what it prints, set takes back: the same words, nothing else
    code, _, err = run(capsys, ["config", "set", fake.target, *lines])
    assert code == 0, err
    assert fake.writes and all(fc == 16 or fc == 6 for fc, _, _ in fake.writes)
    code, again, _ = run(capsys, ["config", "get", fake.target])
    assert again == out


def test_config_get_names_and_set_round_trip(fake, capsys):
    code, out, err = run(capsys, ["config", "set", fake.target, "hold_ms=200", "offset=-1500",
                                  "parity=odd"])
    assert code == 0, err
    assert out.splitlines() == ["hold_ms=200", "offset=-1500", "parity=odd"]
    assert "parity take effect at restart" in err
    # by address; one word with 06, two words with 16, high word first
    assert fake.writes == [(6, 102, [1]), (16, 105, [0xFFFF, 0xFA24]), (6, 114, [200])]
    code, out, _ = run(capsys, ["config", "get", fake.target, "offset", "hold_ms", "parity",
                                "position"])
    assert code == 0
    assert out.splitlines() == ["offset=-1500", "hold_ms=200", "parity=odd", "position=123456"]


def test_baud_is_in_baud_for_set_and_get(fake, capsys):
    code, out, err = run(capsys, ["config", "set", fake.target, "baud=9600"])
    assert code == 0 and out == "baud=9600\n", err
    assert fake.writes == [(6, BY_NAME["baud"].addr, [96])]   # the register holds baud / 100
    code, out, _ = run(capsys, ["config", "get", fake.target, "baud"])
    assert out == "baud=9600\n"
    code, out, err = run(capsys, ["config", "set", fake.target, "baud=96"])
    assert code == 2 and out == ""
    assert err == ("plim config: error: baud=96 is not one of 1200, 2400, 4800, 9600, 19200, "
                   "38400, 57600, 115200 (baud)\n")


def test_config_dump_and_load_round_trip_in_one_write(fake, capsys, tmp_path):
    f = tmp_path / "sensor.cfg"
    code, _, err = run(capsys, ["config", "set", fake.target, "hold_ms=250", "offset=-7",
                                "baud=38400", "direction=inverted"])
    assert code == 0, err
    code, out, err = run(capsys, ["config", "dump", fake.target, str(f)])
    assert code == 0 and out == "" and str(f) in err
    text = f.read_text()
    assert text.startswith("# plim-sensor configuration: slave 1 on ")
    assert f"# map_version={MAP_VERSION} firmware_version=1.2" in text
    assert re.search(r"^hold_ms=250 +# ms: ", text, re.M)
    assert re.search(r"^baud=38400 +# baud: ", text, re.M)
    assert re.search(r"^direction=inverted +# normal \| inverted: Count direction", text, re.M)
    code, _, err = run(capsys, ["config", "dump", fake.target, str(f)])
    assert code == 2 and "exists (--force" in err          # a backup is not written over
    run(capsys, ["config", "defaults", fake.target])
    fake.writes.clear()
    code, out, err = run(capsys, ["config", "load", fake.target, str(f)])
    assert code == 0, err
    assert "hold_ms=250" in out.splitlines() and "not saved" in err
    # every configuration register in one write (16): the sensor applies it whole or not at all
    assert [(fc, addr, len(v)) for fc, addr, v in fake.writes] == [(16, 100, mb.CONFIG_WORDS)]
    code, out, _ = run(capsys, ["config", "dump", fake.target, "-"])
    body = [l for l in out.splitlines() if not l.startswith("#")]
    assert body == [l for l in text.splitlines() if not l.startswith("#")]


@pytest.mark.parametrize("content,needle", [
    ("hold_ms=250\nmin_bits=5\n", "line 2: min_bits=5 is out of range 16..1024 bits"),
    ("# x\nbaud=96\n", "line 2: baud=96 is not one of 1200"),
    ("hold_ms=1\nquality=3\n", "line 2: quality is read-only"),
    ("hold_ms=1\nhold_ms=2\n", "line 2: hold_ms is given twice"),
    ("nonsense\n", "line 1: 'nonsense': expected NAME=VALUE"),
    ("# only comments\n", "no name=value line"),
    ("holdms=1\n", "line 1: no register called 'holdms' (did you mean hold_ms?)"),
])
def test_config_load_checks_every_line_before_writing_anything(fake, capsys, tmp_path, content,
                                                                needle):
    f = tmp_path / "bad.cfg"
    f.write_text(content)
    code, out, err = run(capsys, ["config", "load", fake.target, str(f)])
    assert code == 2 and out == ""
    assert err.startswith(f"plim config: error: {f}: {needle}") and err.count("\n") == 1, err
    assert fake.writes == []


def test_config_load_of_another_map_version_needs_force(fake, capsys, tmp_path):
    f = tmp_path / "old.cfg"
    f.write_text(f"# map_version={MAP_VERSION + 1} firmware_version=9.9\nhold_ms=5\n")
    code, _, err = run(capsys, ["config", "load", fake.target, str(f)])
    assert code == 2 and "register map version" in err and fake.writes == []
    code, _, err = run(capsys, ["config", "load", fake.target, str(f), "--force", "--save"])
    assert code == 0, err
    magic = {n: c for c, n in BY_NAME["command"].names}
    assert fake.writes[-1] == (6, BY_NAME["command"].addr, [magic["save"]])
    code, _, err = run(capsys, ["config", "load", fake.target, str(tmp_path / "none.cfg")])
    assert code == 2 and "cannot read" in err and "none.cfg" in err


def test_config_set_checks_every_value_before_sending_any(fake, capsys):
    code, out, err = run(capsys, ["config", "set", fake.target, "hold_ms=200", "min_bits=5"])
    assert code == 2 and out == ""
    assert err == "plim config: error: min_bits=5 is out of range 16..1024 bits\n"
    assert fake.writes == []
    code, _, err = run(capsys, ["config", "set", fake.target, "quality=5"])
    assert code == 2 and "quality is read-only" in err
    code, _, err = run(capsys, ["config", "set", fake.target, "hold_ms"])
    assert code == 2 and "expected NAME=VALUE" in err
    assert fake.writes == []


def test_sensor_exception_reply_names_code_meaning_and_registers(fake, capsys):
    # both values are in the map's range; the "firmware" holds no tape 7/30
    code, out, err = run(capsys, ["config", "set", fake.target, "tape_degree=7", "tape_id=30"])
    assert code == 1 and out == ""
    assert err == ("plim config: error: exception 03 (illegal data value) writing "
                   f"tape_degree=7, tape_id=30 (slave 1 on {fake.target})\n")
    assert fake.writes == [(16, 110, [7, 30])]       # the pair in one write
    code, out, _ = run(capsys, ["config", "get", fake.target, "tape_degree", "tape_id"])
    assert out.splitlines() == ["tape_degree=16", "tape_id=0"]   # unchanged
    # a write before the refused one is reported as done
    code, out, err = run(capsys, ["config", "set", fake.target, "tape_id=30", "parity=odd",
                                  "tape_degree=7"])
    assert code == 1
    assert err.startswith("plim config: error: exception 03 (illegal data value) writing "
                          "tape_degree=7, tape_id=30 (slave 1 on ")
    assert err.endswith("; parity=1 had been written\n")


def test_exception_reply_to_a_write_the_client_cannot_check(fake):
    with mb.connect(fake.target, timeout=2) as s:
        with pytest.raises(mb.ModbusError) as e:
            s._request("writing quality=1", "write_register", BY_NAME["quality"].addr, 1)
    assert e.value.code == 2
    assert str(e.value).startswith("exception 02 (illegal data address) writing quality=1")


def test_sensor_set_checks_against_the_map_before_sending(fake):
    with mb.connect(fake.target, timeout=2) as s:
        with pytest.raises(mb.ModbusUsageError, match="hold_ms=99999 is out of range 0..10000 ms"):
            s.set("hold_ms", 99999)
        with pytest.raises(mb.ModbusUsageError, match="quality is read-only"):
            s.set("quality", 1)
        with pytest.raises(mb.ModbusUsageError, match="no command 'reboot'"):
            s.command("reboot")
        assert fake.writes == []
        s.set("length_ppm", -20000)
        assert s.get("length_ppm") == -20000
    assert fake.writes == [(6, BY_NAME["length_ppm"].addr, [0xB1E0])]


def test_config_commands_save_defaults_and_preset(fake, capsys):
    magic = {n: c for c, n in BY_NAME["command"].names}
    code, out, _ = run(capsys, ["config", "save", fake.target])
    assert code == 0 and out == "saved\n"
    code, out, _ = run(capsys, ["config", "defaults", fake.target])
    assert code == 0 and out.startswith("defaults restored")
    code, out, err = run(capsys, ["config", "preset", fake.target, "-5000"])
    assert code == 0, err
    assert out == f"offset={-5000 - 123456}\n"
    cmd = BY_NAME["command"].addr
    assert [w for w in fake.writes if w[1] == cmd] == [
        (6, cmd, [magic["save"]]), (6, cmd, [magic["defaults"]]), (6, cmd, [magic["preset"]])]
    assert (16, BY_NAME["preset"].addr, mb.encode("preset", -5000)) in fake.writes
    code, out, _ = run(capsys, ["config", "get", fake.target, "command"])
    assert out == "command=none\n"  # it reads 0: no command


def test_preset_without_a_valid_reading_is_refused_with_exception_04(fake, capsys):
    fake.poke("status", 0)
    code, out, err = run(capsys, ["config", "preset", fake.target])
    assert code == 1 and out == ""
    assert err.startswith("plim config: error: exception 04 (server device failure) "
                          "sending command preset")
    assert err.rstrip().endswith("no valid reading to preset from")


# ------------------------------------------------------------------ identify, scan


def test_identify_reports_43_14_and_17_and_the_map_version(fake, capsys):
    code, out, err = run(capsys, ["identify", fake.target])
    assert code == 0, err
    info = json.loads(out)
    dev = info["device_identification"]
    assert dev["vendor_name"] == "PLIM project" and dev["product_code"] == "plim-sensor"
    assert dev["revision"] == "1.2" and dev["product_name"] == "PLIM linear encoder"
    assert info["server_id"] == {"server_id": "0xB4", "run": True, "additional": "LMB3.1.10",
                                 "raw": LIBMODBUS_SERVER_ID.hex()}
    assert info["map_version"] == MAP_VERSION and info["firmware_version"] == "1.2"
    assert "warning" not in info


def test_scan_finds_the_sensor_and_names_other_devices(fake, capsys):
    code, out, err = run(capsys, ["scan", fake.target, "--slaves", "1,2", "--timeout", "1"])
    assert code == 0
    assert out == f"slave=1 target={fake.target} map_version={MAP_VERSION}\n"
    assert f"plim scan: {fake.target}, slaves 1,2" in err
    assert "slave 2 at" in err
    assert "answers with exception 02 (illegal data address): not a plim-sensor?" in err
    code, out, err = run(capsys, ["scan", fake.target, "--slaves", "2", "--timeout", "1"])
    assert code == 1 and out == "" and f"no sensor found on {fake.target}" in err


@pytest.mark.parametrize("argv,needle", [
    (["scan", "/dev/null", "--slaves", "0-3"], "--slaves: 0-3 is outside 1..247"),
    (["scan", "/dev/null", "--parity", "E,X"], "--parity: 'X' is not one of E, O, N"),
    (["read", "tcp:127.0.0.1:1", "--slave", "248"], "slave address must be 1..247 (got 248)"),
    (["read", "tcp:127.0.0.1:1", "--timeout", "0"], "timeout must be in (0, 60] s"),
    (["monitor", "tcp:127.0.0.1:1", "--interval", "0"], "--interval must be greater than 0"),
])
def test_bad_options_are_usage_errors(capsys, argv, needle):
    code, out, err = run(capsys, argv)
    assert code == 2 and out == "" and needle in err and len(err.splitlines()) == 1


# ------------------------------------------------------------------ failures on the line


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connection_refused_is_one_clear_line(capsys):
    port = _free_port()
    code, out, err = run(capsys, ["read", f"tcp:127.0.0.1:{port}", "--timeout", "0.5"])
    assert code == 1 and out == ""
    assert err == (f"plim read: error: cannot connect to tcp:127.0.0.1:{port}: connection "
                   f"refused (nothing listens there; is plim-sensor running with --tcp "
                   f"127.0.0.1:{port}?)\n")


def test_no_reply_within_the_timeout_names_slave_link_and_request(capsys):
    with socket.socket() as silent:       # accepts connections (backlog), never answers
        silent.bind(("127.0.0.1", 0))
        silent.listen(4)
        target = f"tcp:127.0.0.1:{silent.getsockname()[1]}"
        t0 = time.monotonic()
        code, out, err = run(capsys, ["read", target, "--timeout", "0.2", "--slave", "7"])
        took = time.monotonic() - t0
        assert code == 1 and out == ""
        assert err == (f"plim read: error: no reply from slave 7 on {target} within 0.2 s "
                       "(reading the measurement block, registers 0..45)\n")
        assert 0.15 < took < 2
        code, out, err = run(capsys, ["monitor", target, "--timeout", "0.1", "--count", "2",
                                      "--interval", "0.01"])
        assert code == 1
        assert out.count("error: no reply from slave 1") == 2
        assert err == "plim monitor: 2 of 2 polls failed\n"


def test_connection_closed_without_a_reply(capsys):
    with socket.socket() as rude:         # accepts, reads the request, hangs up
        rude.bind(("127.0.0.1", 0))
        rude.listen(1)
        target = f"tcp:127.0.0.1:{rude.getsockname()[1]}"

        def hang_up():
            conn, _ = rude.accept()
            conn.recv(64)
            conn.close()

        t = threading.Thread(target=hang_up, daemon=True)
        t.start()
        code, out, err = run(capsys, ["config", "get", target, "hold_ms", "--timeout", "2"])
        t.join(2)
    assert code == 1 and out == ""
    assert err == (f"plim config: error: lost the connection to {target} with no reply from "
                   "slave 1 (reading hold_ms, register 114)\n")


def test_missing_serial_device(capsys):
    code, out, err = run(capsys, ["read", "/dev/ttyPLIM-none"])
    assert code == 1 and err == "plim read: error: no such serial device /dev/ttyPLIM-none\n"
    code, out, err = run(capsys, ["scan", "/dev/ttyPLIM-none", "--slaves", "1"])
    assert code == 1 and err.endswith("no such serial device /dev/ttyPLIM-none\n")


# ------------------------------------------------------------------ RTU on a pseudo-terminal


def crc16(frame: bytes) -> bytes:
    """Modbus RTU CRC, low byte first."""
    crc = 0xFFFF
    for b in frame:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return bytes([crc & 0xFF, crc >> 8])


def test_crc16_of_a_literal_frame():
    assert crc16(bytes.fromhex("010300680001")) == bytes.fromhex("05d6")


@pytest.fixture
def pty_line():
    pytest.importorskip("serial")
    if not hasattr(os, "openpty"):
        pytest.skip("no pseudo-terminals here")
    master, slave = os.openpty()
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def _rtu_responder(master, words, requests, n):
    """Answer N function-03 requests on the pty master from WORDS, as RTU frames."""
    buf = b""
    while len(requests) < n:
        buf += os.read(master, 256)
        while len(buf) >= 8:
            req, buf = buf[:8], buf[8:]
            requests.append(req)
            assert crc16(req[:6]) == req[6:]
            addr, count = int.from_bytes(req[2:4], "big"), int.from_bytes(req[4:6], "big")
            body = bytes([req[0], 3, 2 * count]) + b"".join(
                w.to_bytes(2, "big") for w in words[addr:addr + count])
            os.write(master, body + crc16(body))


def test_read_over_rtu_sends_literal_frames(pty_line, capsys):
    master, path = pty_line
    requests = []
    t = threading.Thread(target=_rtu_responder, args=(master, map_words(BLOCK), requests, 1),
                         daemon=True)
    t.start()
    # a pty takes no parity; the line settings are the host side's only
    code, out, err = run(capsys, ["read", path, "--parity", "N", "--timeout", "1"])
    t.join(2)
    assert code == 0, err
    # one request: the block carries its own unit
    assert requests == [bytes.fromhex("01030000002e") + crc16(bytes.fromhex("01030000002e"))]
    assert json.loads(out)["position"] == 123.456


def test_no_reply_on_a_serial_line_names_the_line_settings(pty_line, capsys):
    master, path = pty_line
    code, out, err = run(capsys, ["read", path, "--parity", "N", "--baud", "9600", "--stop", "2",
                                  "--timeout", "0.2", "--slave", "5"])
    assert code == 1 and out == ""
    assert err == (f"plim read: error: no reply from slave 5 on {path} at 9600 8N2 within 0.2 s "
                   "(reading the measurement block, registers 0..45)\n")
    sent = os.read(master, 64)
    assert sent == bytes.fromhex("05030000002e") + crc16(bytes.fromhex("05030000002e"))
