"""plim.modbus without a device: the measurement block and register values
to and from words (high word first), checked against the register map."""

import pytest

from plim import modbus as mb
from plim.registers import BY_NAME, REGISTERS, STATUS_BITS, STATUS_UNSAVED, STATUS_VALID


def block(**values):
    """A measurement block (BLOCK_WORDS words) with VALUES (raw) in their
    registers; map_version 2 unless given."""
    values.setdefault("map_version", 2)
    words = [0] * mb.BLOCK_WORDS
    for name, value in values.items():
        reg = BY_NAME[name]
        words[reg.addr - mb.BLOCK_START:reg.addr - mb.BLOCK_START + reg.words] = \
            mb.encode(name, value)
    return words


def test_block_is_registers_0_to_45_and_config_100_to_123():
    assert (mb.BLOCK_START, mb.BLOCK_WORDS) == (0, 46)
    assert (mb.CONFIG_START, mb.CONFIG_WORDS) == (100, 24)
    assert mb.UNIT_MM == {0: 0.001, 1: 0.01, 2: 0.1, 3: 1.0}


def test_multi_word_values_are_high_word_first_and_two_complement():
    assert mb.encode("position", 0x12345678) == [0x1234, 0x5678]
    assert mb.encode("offset", -1) == [0xFFFF, 0xFFFF]
    assert mb.encode("offset", -1_000_000_000) == [0xC465, 0x3600]
    assert mb.encode("length_ppm", -20000) == [0xB1E0]
    assert mb.encode("timestamp", (1 << 40) + 5) == [0, 0x100, 0, 5]
    assert mb.decode("offset", [0xC465, 0x3600]) == -1_000_000_000
    assert mb.decode("length_ppm", [0xB1E0]) == -20000
    assert mb.decode("frame", [0xFFFF, 0xFFFF]) == 0xFFFFFFFF      # u32: no sign
    assert mb.decode("hold_ms", [0x8000]) == 0x8000                 # u16: no sign
    assert mb.decode("lateral", [0x8000]) == -0x8000                # i16


@pytest.mark.parametrize("reg", [r for r in REGISTERS if r.access != "r"], ids=lambda r: r.name)
def test_every_writable_register_round_trips_its_limits(reg):
    for value in (reg.values or (reg.min, reg.max, reg.default)):
        words = mb.encode(reg.name, value)
        assert len(words) == reg.words and all(0 <= w <= 0xFFFF for w in words)
        assert mb.decode(reg.name, words) == value


@pytest.mark.parametrize("name,value,needle", [
    ("hold_ms", 10001, "hold_ms=10001 is out of range 0..10000 ms"),
    ("hold_ms", -1, "hold_ms=-1 is out of range 0..10000 ms"),
    ("length_ppm", -20001, "length_ppm=-20001 is out of range -20000..20000 ppm"),
    ("offset", 1_000_000_001, "offset=1000000001 is out of range -1000000000..1000000000 um"),
    ("slave", 0, "slave=0 is out of range 1..247"),
    ("parity", 3, "parity=3 is out of range 0..2 (0 none, 1 odd, 2 even)"),
    ("baud", 19200, "baud=19200 is not one of 12, 24, 48, 96, 192, 384, 576, 1152 (100 baud)"),
    ("command", 1, "command=1 is not one of 0 none, 21334 save, 17478 defaults, 20562 preset, "
                   "21836 unlock, 19531 lock, 21326 snapshot"),
    ("position", 1 << 31, "position=2147483648 is out of range -2147483648..2147483647 counts"),
    ("hold_ms", 1.5, "hold_ms=1.5 is not an integer"),
    ("hold_ms", True, "hold_ms=True is not an integer"),
])
def test_range_checks_name_the_register_value_and_range(name, value, needle):
    with pytest.raises(mb.ModbusUsageError) as e:
        mb.encode(name, value)
    assert str(e.value) == needle


def test_unknown_register_is_named_with_a_suggestion():
    with pytest.raises(mb.ModbusUsageError,
                       match=r"no register called 'hold_m' \(did you mean hold_ms\?\)"):
        mb.encode("hold_m", 1)


def test_parse_value_takes_integers_hex_and_value_names():
    assert mb.parse_value("hold_ms", "200") == 200
    assert mb.parse_value("tape_id", "0x10") == 16
    assert mb.parse_value("parity", "even") == 2
    assert mb.parse_value("unit", "0.01MM") == 1
    assert mb.parse_value("direction", "inverted") == 1
    assert mb.parse_value("offset", "-1500") == -1500
    with pytest.raises(mb.ModbusUsageError,
                       match=r"parity='evn' is not an integer or one of none, odd, even"):
        mb.parse_value("parity", "evn")
    with pytest.raises(mb.ModbusUsageError, match="hold_ms=99999 is out of range"):
        mb.parse_value("hold_ms", "99999")


def test_decode_block_scales_to_host_units_and_keeps_signs():
    words = block(position=-123456, status=STATUS_VALID | STATUS_UNSAVED, quality=87, bits=40,
                  errors=1, ppb=620, velocity=-2500, lateral=-15, angle=-123, frame=70000,
                  timestamp=(1 << 40) + 5, error_code=0, latency=1234, age=12,
                  frames=100000, valid_frames=99999, bad_crc=3, exceptions=2, requests=65537,
                  framing_errors=4, tape_um=-7, map_version=2, firmware_version=0x0102,
                  active_slave=1,
                  active_baud=192, active_parity=2, active_stop=1)
    r = mb.decode_block(words)
    assert r["position"] == -123.456 and isinstance(r["position"], float)
    assert r["position_counts"] == -123456 and r["unit"] == "0.001mm"
    assert r["status"] == ["valid", "unsaved"] and r["valid"] is True
    assert r["status_word"] == 0x101
    assert (r["quality"], r["bits"], r["errors"]) == (87, 40, 1)
    assert r["ppb"] == 6.2 and r["lateral"] == -1.5 and r["angle"] == -1.23
    assert r["velocity"] == -2.5
    assert r["frame"] == 70000 and r["timestamp"] == (1 << 40) + 5
    assert (r["error_code"], r["error"]) == (0, "ok")
    assert (r["latency"], r["age"]) == (1234, 12)
    assert (r["frames"], r["valid_frames"], r["bad_crc"], r["exceptions"], r["requests"]) == \
        (100000, 99999, 3, 2, 65537)
    assert r["framing_errors"] == 4
    assert r["tape_um"] == -7
    assert r["firmware_version"] == "1.2" and r["map_version"] == 2
    assert (r["active_slave"], r["active_baud"], r["active_parity"], r["active_stop"]) == \
        (1, 19200, 2, 1)
    assert set(r) <= set(mb.READING_UNITS)


@pytest.mark.parametrize("unit,position,velocity", [
    (0, 1234.567, -2.5), (1, 12345.67, -25.0), (2, 123456.7, -250.0), (3, 1234567.0, -2500.0)])
def test_decode_block_position_and_velocity_follow_the_unit_in_the_block(unit, position,
                                                                        velocity):
    words = block(position=1234567, status=STATUS_VALID, velocity=-2500, position_unit=unit)
    # a unit read before (here: always 0.001 mm) does not count against the block's own
    for stale in (None, 0, 3):
        r = mb.decode_block(words, stale)
        assert r["position"] == pytest.approx(position) and isinstance(r["position"], float)
        assert r["velocity"] == pytest.approx(velocity) and isinstance(r["velocity"], float)
        assert r["unit"] == dict(BY_NAME["unit"].names)[unit]


@pytest.mark.parametrize("unit,position", [(0, 1234.567), (3, 1234567.0)])
def test_a_map_version_1_block_is_scaled_by_the_unit_given(unit, position):
    words = block(position=1234567, status=STATUS_VALID, map_version=1)
    assert mb.decode_block(words, unit)["position"] == pytest.approx(position)
    with pytest.raises(mb.ModbusUsageError, match="map version 1 does not say its unit"):
        mb.decode_block(words)


def test_invalid_position_sentinel_gives_none():
    words = block(position=mb.INVALID_POSITION, status=1 << dict(
        (n, b) for b, n in STATUS_BITS)["no_tape"], error_code=1)
    assert words[0:2] == [0x8000, 0x0000]
    r = mb.decode_block(words)
    assert r["position"] is None and r["position_counts"] == -2147483648
    assert r["valid"] is False and r["status"] == ["no_tape"] and r["error"] == "no_tape"
    # one count above the sentinel is a position
    assert mb.decode_block(block(position=mb.INVALID_POSITION + 1))["position"] == -2147483.647


def test_decode_block_rejects_a_short_block_and_a_bad_unit():
    with pytest.raises(mb.ModbusUsageError, match="46 words"):
        mb.decode_block([0] * 45)
    with pytest.raises(mb.ModbusUsageError, match="unit=4"):
        mb.decode_block(block(map_version=1), unit=4)
    with pytest.raises(mb.ModbusUsageError, match="unit=4"):
        mb.decode_block(block(position_unit=4))


@pytest.mark.parametrize("target,kind,address,port", [
    ("tcp:127.0.0.1:1502", "tcp", "127.0.0.1", 1502),
    ("127.0.0.1:1502", "tcp", "127.0.0.1", 1502),
    ("tcp:sensor.local", "tcp", "sensor.local", 502),
    ("[::1]:1502", "tcp", "::1", 1502),
    ("/dev/ttyUSB0", "rtu", "/dev/ttyUSB0", 0),
    ("COM3", "rtu", "COM3", 0),
    ("rfc2217://host:2217", "rtu", "rfc2217://host:2217", 0),
])
def test_parse_target(target, kind, address, port):
    link = mb.parse_target(target)
    assert (link.kind, link.address, link.port) == (kind, address, port)


def test_link_names_the_line_settings():
    link = mb.parse_target("/dev/ttyX", baud=9600, parity="o", stop=2)
    assert str(link) == "/dev/ttyX at 9600 8O2"
    assert str(mb.parse_target("tcp:[::1]:1502")) == "tcp:[::1]:1502"
    with pytest.raises(mb.ModbusUsageError, match="parity must be E, O or N"):
        mb.parse_target("/dev/ttyX", parity="X")
    with pytest.raises(mb.ModbusUsageError, match="port must be 1..65535"):
        mb.parse_target("tcp:localhost:70000")


def test_exception_text_names_code_and_meaning():
    assert mb.exception_text(3) == "exception 03 (illegal data value)"
    assert mb.exception_text(0x0B) == "exception 0B (gateway target device failed to respond)"
    assert mb.exception_text(0x42) == "exception 42 (unknown code)"


def test_reply_timeout_grows_at_low_baud_rates():
    assert mb.reply_timeout(1200) > 0.2 > mb.reply_timeout(19200) > mb.reply_timeout(115200) > 0.02
