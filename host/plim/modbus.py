"""A Modbus client for plim-sensor: the register map as values in host units.

The sensor serves one register map (docs/registers.md, generated with
plim.registers from firmware/registers.toml) over Modbus RTU on a serial
line or over Modbus TCP, e.g.::

    build/bin/plim-sensor --port /dev/ttyUSB0 --baud 19200 --parity E --stop 1 \\
        --slave 1 --source profiles:axis.txt
    build/bin/plim-sensor --tcp 127.0.0.1:1502 --source profiles:axis.txt

and on the host::

    with connect("/dev/ttyUSB0", baud=19200, parity="E") as s:   # or "tcp:127.0.0.1:1502"
        r = s.read()              # r["position"] in mm, r["status"] names, ...
        s.set("hold_ms", 200)     # checked against the map, then function 06
        s.command("save")

Two layers:

* pure functions that need no device and no pymodbus: :func:`decode_block`
  (the measurement block, registers 0..45, to a dict in host units),
  :func:`decode` / :func:`encode` (one register's words, high word first, to
  and from its integer value), :func:`check` and :func:`parse_value`
  (a value against the map's range, values and names);
* :func:`connect` and :class:`Sensor`, over pymodbus 3.x (the ``modbus``
  extra: ``pip install 'plim[modbus]'``).

Errors: :class:`ModbusUsageError` (a ValueError) for what is wrong before
anything is sent (unknown register, value out of range, bad target or line
setting); :class:`ModbusError` for what failed on the line, its message
naming the request, the slave and the link (no reply within the timeout, an
exception reply by code and meaning, connection refused, a missing device).
"""

from __future__ import annotations

import difflib
import errno
import logging
import math
import os
import re
import socket
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

from .registers import BY_NAME, MAP_VERSION, REGISTERS, STATUS_BITS, Register

__all__ = [
    "ModbusError", "ModbusUsageError", "Link", "Sensor", "connect", "parse_target",
    "decode_block", "decode", "encode", "check", "parse_value", "lookup",
    "BLOCK_START", "BLOCK_WORDS", "CONFIG_START", "CONFIG_WORDS", "INVALID_POSITION",
    "UNIT_MM", "READING_UNITS", "EXCEPTION_NAMES", "exception_text", "host_scale", "host_value",
    "reply_timeout", "value_text",
]

# ------------------------------------------------------------------ the map

#: Raw value of register position while status bit valid is 0.
INVALID_POSITION = -(1 << 31)

_BLOCK_REGS = tuple(r for r in REGISTERS if r.access == "r")
_CONFIG_REGS = tuple(r for r in REGISTERS if r.access == "rw")

#: The measurement block: every read-only register, latched by the sensor so
#: that one request returns one frame's values (registers 0..45).
BLOCK_START = min(r.addr for r in _BLOCK_REGS)
BLOCK_WORDS = max(r.addr + r.words for r in _BLOCK_REGS) - BLOCK_START

#: The configuration registers (access rw), read with one request.
CONFIG_START = min(r.addr for r in _CONFIG_REGS)
CONFIG_WORDS = max(r.addr + r.words for r in _CONFIG_REGS) - CONFIG_START

#: mm per count of position and velocity, by the code in register unit
#: (from its value names, "0.001mm" ...).
UNIT_MM: Dict[int, float] = {code: float(name[:-2]) for code, name in BY_NAME["unit"].names
                             if name.endswith("mm")}

_TYPE_RANGE = {
    "u16": (0, 0xFFFF), "i16": (-0x8000, 0x7FFF),
    "u32": (0, 0xFFFFFFFF), "i32": (-0x80000000, 0x7FFFFFFF),
    "u64": (0, 0xFFFFFFFFFFFFFFFF),
}

#: Modbus exception codes and their meanings (Modbus Application Protocol 1.1b3, 7).
EXCEPTION_NAMES = {
    0x01: "illegal function",
    0x02: "illegal data address",
    0x03: "illegal data value",
    0x04: "server device failure",
    0x05: "acknowledge",
    0x06: "server device busy",
    0x07: "negative acknowledge",
    0x08: "memory parity error",
    0x0A: "gateway path unavailable",
    0x0B: "gateway target device failed to respond",
}


def exception_text(code: int) -> str:
    """``exception 03 (illegal data value)``: a Modbus exception code, in hex, and its meaning."""
    return f"exception {code:02X} ({EXCEPTION_NAMES.get(code, 'unknown code')})"


class ModbusUsageError(ValueError):
    """A request that the register map does not allow, or a bad target or
    line setting: found before anything is sent."""


class ModbusError(Exception):
    """A request that failed on the line: no reply, an exception reply, a
    connection or device that cannot be opened. The message says what.

    ``code`` is the Modbus exception code of an exception reply, else None.
    """

    def __init__(self, message: str, code: Optional[int] = None):
        super().__init__(message)
        self.code = code


class ConnectionLost(ModbusError):
    """The connection closed or reset under a request, with no reply: the
    peer closed it (plim-sensor closes a TCP client idle longer than
    --tcp-idle-s), or the device went away. The link is closed; the next
    request opens it again."""


def lookup(name: str) -> Register:
    """The register called NAME (ModbusUsageError, with a suggestion, if none is)."""
    try:
        return BY_NAME[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(BY_NAME), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ModbusUsageError(f"no register called {name!r}{hint}") from None


def host_scale(reg: Register, unit_mm: float = UNIT_MM[0]) -> Tuple[Optional[float], str]:
    """(factor, host unit) that turn the raw value of REG into host units.

    From the register's unit in the map: "0.01 px" gives (0.01, "px"),
    "100 baud" (100, "baud"), the configured unit (UNIT_MM) gives mm and
    mm/s; a unit without a factor ("ms", "bits", "code") gives (None, unit).
    """
    if reg.unit.startswith("configured unit per second"):
        return unit_mm, "mm/s"
    if reg.unit.startswith("configured unit"):
        return unit_mm, "mm"
    m = re.fullmatch(r"(\d*\.?\d+) (\S+)", reg.unit)
    if m:
        return float(m.group(1)), m.group(2)
    return None, reg.unit


def _scaled(raw: int, factor: Optional[float], as_float: bool = False):
    if as_float:
        return float(round(raw * (factor or 1.0), max(0, -math.floor(math.log10(factor or 1.0)))))
    if factor is None or factor == 1:
        return raw
    if factor >= 1 and float(factor).is_integer():
        return raw * int(factor)
    return round(raw * factor, max(0, -math.floor(math.log10(factor))))


def host_value(name: str, raw: int, unit: int = 0):
    """RAW, the value of register NAME, in host units (host_scale; UNIT is the
    code in register unit, for position and velocity)."""
    factor, _ = host_scale(lookup(name), UNIT_MM[unit])
    return _scaled(raw, factor)


#: Host units of the values in a decode_block() dict ("" for plain counts).
READING_UNITS: Dict[str, str] = {}
for _r in _BLOCK_REGS:
    _f, _u = host_scale(_r)
    READING_UNITS[_r.name] = "" if _u == "-" else _u
READING_UNITS.update(position_counts="counts", status="names", status_word="bits",
                     valid="", unit="", error="name", firmware_version="")
READING_UNITS.pop("position_unit", None)
del _r, _f, _u

# ------------------------------------------------------------------ pure codec


def decode(name: str, words) -> int:
    """The integer value of register NAME from its words (high word first),
    signed for i16/i32 registers."""
    reg = lookup(name)
    if len(words) != reg.words:
        raise ModbusUsageError(f"{name} takes {reg.words} words (got {len(words)})")
    value = 0
    for w in words:
        if not 0 <= int(w) <= 0xFFFF:
            raise ModbusUsageError(f"{name}: word {w} is not a 16-bit value")
        value = (value << 16) | int(w)
    if reg.signed and value >= 1 << (16 * reg.words - 1):
        value -= 1 << (16 * reg.words)
    return value


def check(name: str, value: int) -> Register:
    """Check VALUE for register NAME against its type, range and allowed
    values in the map; return the register, or raise ModbusUsageError naming
    the register, the value and what is allowed."""
    reg = lookup(name)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ModbusUsageError(f"{name}={value!r} is not an integer")
    unit = ("" if reg.unit in ("-", "code", "magic") else
            " counts" if reg.unit.startswith("configured") else f" {reg.unit}")
    names = ", ".join(f"{c} {n}" for c, n in reg.names)
    if reg.values is not None:
        if value not in reg.values:
            allowed = names if reg.names else ", ".join(map(str, reg.values))
            raise ModbusUsageError(f"{name}={value} is not one of {allowed}"
                                   + (f" ({reg.unit})" if unit and not reg.names else ""))
        return reg
    lo, hi = _TYPE_RANGE[reg.type]
    if reg.min is not None:
        lo = max(lo, reg.min)
    if reg.max is not None:
        hi = min(hi, reg.max)
    if not lo <= value <= hi:
        raise ModbusUsageError(f"{name}={value} is out of range {lo}..{hi}{unit}"
                               + (f" ({names})" if names else ""))
    return reg


def encode(name: str, value: int) -> List[int]:
    """The words of register NAME holding VALUE, high word first, after
    check() (ModbusUsageError naming the register when the map does not allow it)."""
    reg = check(name, value)
    raw = value & ((1 << (16 * reg.words)) - 1)
    return [(raw >> (16 * (reg.words - 1 - i))) & 0xFFFF for i in range(reg.words)]


def _text_factor(reg: Register) -> int:
    """The whole factor between a register's raw value and the value its
    text form is in (100 for baud, in 100 baud: the text says 19200), or 1."""
    factor, _ = host_scale(reg)
    return int(factor) if factor and factor > 1 and float(factor).is_integer() \
        and not reg.unit.startswith("configured") else 1


def parse_value(name: str, text: str) -> int:
    """The raw value of register NAME from its text form, as ``plim config
    set`` and ``config load`` take it and ``value_text()`` writes it: an
    integer (decimal or 0x hex) in the register's host unit (baud in baud:
    baud=19200 is raw 192), or one of its value names (parity=even,
    unit=0.01mm, direction=inverted); checked against the map."""
    reg = lookup(name)
    t = text.strip()
    for code, nm in reg.names:
        if t.lower() == nm.lower():
            return code
    try:
        value = int(t, 0)
    except ValueError:
        names = " or one of " + ", ".join(n for _, n in reg.names) if reg.names else ""
        raise ModbusUsageError(f"{name}={text!r} is not an integer{names}") from None
    factor = _text_factor(reg)
    if factor > 1:
        _, unit = host_scale(reg)
        allowed = ", ".join(str(v * factor) for v in reg.values or ())
        if value % factor or (reg.values is not None and value // factor not in reg.values):
            raise ModbusUsageError(f"{name}={t} is not one of {allowed} ({unit})")
        value //= factor
    check(name, value)
    return value


def value_text(name: str, raw: int) -> str:
    """The text form of RAW for register NAME, which parse_value() takes
    back: its value name if it has one, else the integer in the register's
    host unit (baud in baud)."""
    reg = lookup(name)
    names = dict(reg.names)
    if raw in names:
        return names[raw]
    return str(raw * _text_factor(reg))


def decode_block(words, unit: Optional[int] = None) -> dict:
    """The measurement block (registers BLOCK_START.., BLOCK_WORDS words, as
    read in one request) as a dict in host units, keyed by register name.

    Position and velocity are scaled by the unit in the block itself
    (register position_unit, latched with them: map version 2 on). UNIT,
    the code of register unit (0: 0.001 mm ... 3: 1 mm), is for a sensor
    with map version 1, whose block has no unit; given with a block that
    has one, the block's wins. Values:

    * position: mm (float), None while the sensor reports the invalid-position
      sentinel -2147483648; position_counts: the raw count; unit: its name;
    * status: the names of the bits set (plim.registers.STATUS_BITS);
      status_word: the raw bits; valid: status bit valid;
    * quality %, bits, errors; ppb, lateral: px; velocity: mm/s; angle: deg;
    * frame, timestamp (us, the sensor's CLOCK_MONOTONIC), error_code and
      error (its name), latency us, age ms, the counters frames, valid_frames,
      bad_crc, framing_errors, exceptions, requests; tape_um: um;
    * map_version, firmware_version ("major.minor"), active_slave,
      active_baud (baud, 0 on TCP), active_parity (code), active_stop.

    READING_UNITS gives the unit of each key.
    """
    if len(words) < BLOCK_WORDS:
        raise ModbusUsageError(f"the measurement block has {BLOCK_WORDS} words (got {len(words)})")
    at = BY_NAME["map_version"].addr - BLOCK_START
    if words[at] >= 2:
        unit = words[BY_NAME["position_unit"].addr - BLOCK_START]
    elif unit is None:
        raise ModbusUsageError(f"a block of register map version {words[at]} does not say its "
                               "unit: give the code of register unit")
    if unit not in UNIT_MM:
        raise ModbusUsageError(f"unit={unit} is not one of "
                               + ", ".join(f"{c} {n}" for c, n in BY_NAME['unit'].names))
    unit_mm = UNIT_MM[unit]
    out: dict = {}
    for reg in _BLOCK_REGS:
        off = reg.addr - BLOCK_START
        raw = decode(reg.name, words[off:off + reg.words])
        factor, _ = host_scale(reg, unit_mm)
        if reg.name == "position":
            out["position"] = (None if raw == INVALID_POSITION
                               else _scaled(raw, factor, as_float=True))
            out["position_counts"] = raw
        elif reg.name == "position_unit":
            out["unit"] = dict(BY_NAME["unit"].names)[unit]
        elif reg.name == "status":
            out["status"] = [nm for bit, nm in STATUS_BITS if raw >> bit & 1]
            out["status_word"] = raw
            out["valid"] = bool(raw & 1)
        elif reg.name == "velocity":
            out[reg.name] = _scaled(raw, factor, as_float=True)
        elif reg.name == "firmware_version":
            out[reg.name] = f"{raw >> 8}.{raw & 0xFF}"
        elif reg.name == "error_code":
            out[reg.name] = raw
            out["error"] = dict(reg.names).get(raw, f"code {raw}")
        else:
            out[reg.name] = _scaled(raw, factor)
    out.setdefault("unit", dict(BY_NAME["unit"].names)[unit])
    return out


# ------------------------------------------------------------------ the link


@dataclass(frozen=True)
class Link:
    """Where the sensor is: a serial line (RTU) or a TCP endpoint."""

    kind: str                 # "rtu" or "tcp"
    address: str              # serial device (or pyserial URL), or TCP host
    port: int = 0             # TCP port
    baud: int = 19200         # serial only: bits per second
    parity: str = "E"         # serial only: E, O or N
    stop: int = 1             # serial only: stop bits

    def __str__(self) -> str:
        if self.kind == "tcp":
            host = f"[{self.address}]" if ":" in self.address else self.address
            return f"tcp:{host}:{self.port}"
        return f"{self.address} at {self.baud} 8{self.parity}{self.stop}"


def parse_target(target: str, *, baud: int = 19200, parity: str = "E", stop: int = 1) -> Link:
    """A Link from TARGET: ``tcp:HOST:PORT``, ``HOST:PORT`` (``[::1]:1502``
    for IPv6; tcp:HOST alone means port 502) or a serial device path
    (``/dev/ttyUSB0``, ``COM3``) or pyserial URL (``rfc2217://host:port``)."""
    t = target.strip()
    if not t:
        raise ModbusUsageError("empty target: give a serial device or tcp:HOST:PORT")
    tcp = t[4:] if t.lower().startswith("tcp:") else None
    if tcp is None and "://" not in t and not t.startswith(("/", ".")) \
            and re.fullmatch(r"(\[[^\]]+\]|[^:/\\]+):\d+", t):
        tcp = t
    if tcp is not None:
        m = re.fullmatch(r"(\[([^\]]+)\]|([^:]*))(?::(\d+))?", tcp)
        host = (m.group(2) or m.group(3)) if m else None
        if not m or not host:
            raise ModbusUsageError(f"target {target!r}: expected tcp:HOST:PORT")
        port = int(m.group(4)) if m.group(4) else 502
        if not 1 <= port <= 65535:
            raise ModbusUsageError(f"target {target!r}: port must be 1..65535")
        return Link("tcp", host, port)
    parity = str(parity).upper()
    if parity not in ("E", "O", "N"):
        raise ModbusUsageError(f"parity must be E, O or N (got {parity!r})")
    if stop not in (1, 2):
        raise ModbusUsageError(f"stop bits must be 1 or 2 (got {stop})")
    if not isinstance(baud, int) or not 50 <= baud <= 4_000_000:
        raise ModbusUsageError(f"baud rate must be 50..4000000 (got {baud})")
    return Link("rtu", t, 0, baud, parity, stop)


def reply_timeout(baud: int, words: int = 1) -> float:
    """The shortest sensible reply timeout in s on a serial line at BAUD: a
    request and a reply of WORDS registers (11 bit times a character, 3.5
    characters of silence each) plus 20 ms for the sensor to answer."""
    chars = 8 + 3.5 + 5 + 2 * words + 3.5
    return chars * 11.0 / baud + 0.02


def _pymodbus():
    try:
        from pymodbus.client import ModbusSerialClient, ModbusTcpClient
        from pymodbus.pdu.other_message import ReportDeviceIdResponse
    except ImportError:
        raise ModbusError("the Modbus tools need pymodbus and pyserial: "
                          "pip install 'plim[modbus]'") from None
    # pymodbus logs every timeout and refused connection at level ERROR; with
    # no handler configured Python would print them to stderr. The errors
    # reach the caller as ModbusError instead.
    lg = logging.getLogger("pymodbus")
    if not any(isinstance(h, logging.NullHandler) for h in lg.handlers):
        lg.addHandler(logging.NullHandler())
    return ModbusSerialClient, ModbusTcpClient, ReportDeviceIdResponse


_REPORT_ID_CLASS = None


def _report_id_response_class():
    """A function 17 reply class that keeps the whole data field.

    pymodbus 3.16's ReportDeviceIdResponse takes the LAST byte of the field
    for the run indicator and the rest for the identifier; the protocol (and
    libmodbus, which plim-sensor is built on) sends server ID, then run
    indicator (0x00 off, 0xFF on), then additional data. The raw field is
    kept here and split in Sensor.report_server_id()."""
    global _REPORT_ID_CLASS
    if _REPORT_ID_CLASS is None:
        _, _, base = _pymodbus()

        class ReportServerIdResponse(base):  # type: ignore[misc, valid-type]
            raw = b""

            # pymodbus 3.16 calls x_decode; earlier 3.x, decode
            if hasattr(base, "x_decode"):
                def x_decode(self, data: bytes) -> None:
                    super().x_decode(data)
                    self.raw = bytes(data[1:1 + self.byte_count])
            else:
                def decode(self, data: bytes) -> None:
                    super().decode(data)
                    self.raw = bytes(data[1:1 + self.byte_count])

        _REPORT_ID_CLASS = ReportServerIdResponse
    return _REPORT_ID_CLASS


def _serial_error(link: Link, exc: Exception) -> ModbusError:
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code == errno.ENOENT or "No such file" in text:
        return ModbusError(f"no such serial device {link.address}")
    if code == errno.EACCES or "Permission denied" in text:
        return ModbusError(f"cannot open {link.address}: permission denied "
                           "(is your user in the group that owns it, e.g. dialout?)")
    if code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK) or "lock" in text.lower():
        return ModbusError(f"cannot open {link.address}: in use by another program")
    if code == errno.EINVAL or (getattr(exc, "args", None) and exc.args[0] == errno.EINVAL):
        return ModbusError(f"cannot open {link}: the device does not take these line settings")
    return ModbusError(f"cannot open {link}: {text}")


_OBJECT_NAMES = {0: "vendor_name", 1: "product_code", 2: "revision", 3: "vendor_url",
                 4: "product_name", 5: "model_name", 6: "user_application_name"}


class Sensor:
    """One plim-sensor on a link, at slave address ``slave`` (RTU address or
    TCP unit identifier, 1..247). Made by connect(); a context manager.

    Values are raw register values (the map's units, e.g. hold_ms in ms,
    offset in um, baud in 100 baud) except in read(), which returns host
    units (see decode_block). Every request waits ``timeout`` s for a reply.
    """

    def __init__(self, client, link: Link, *, slave: int = 1, timeout: float = 1.0):
        self._client = client
        self.link = link
        self.slave = slave
        self.timeout = timeout
        client.register(_report_id_response_class())

    # -- connection

    def open(self) -> None:
        """Open the serial device or TCP connection (again, after a loss).

        Done here and handed to the pymodbus client (its ``socket``) because
        pymodbus's own connect() logs the reason a connection fails and
        returns only False; here it becomes the ModbusError's message."""
        if getattr(self._client, "socket", None) is not None:
            return
        link = self.link
        if link.kind == "tcp":
            try:
                sock = socket.create_connection((link.address, link.port), timeout=self.timeout)
            except ConnectionRefusedError:
                raise ModbusError(
                    f"cannot connect to {link}: connection refused (nothing listens there; "
                    f"is plim-sensor running with --tcp {link.address}:{link.port}?)") from None
            except socket.timeout:
                raise ModbusError(f"cannot connect to {link}: no answer within "
                                  f"{self.timeout:g} s") from None
            except socket.gaierror:
                raise ModbusError(f"cannot connect to {link}: "
                                  f"unknown host {link.address!r}") from None
            except OSError as e:
                raise ModbusError(f"cannot connect to {link}: {e.strerror or e}") from None
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client.socket = sock
            return
        import serial

        if os.name == "posix" and "://" not in link.address and not os.path.exists(link.address):
            raise ModbusError(f"no such serial device {link.address}")
        ser = None
        try:
            ser = serial.serial_for_url(
                link.address, baudrate=link.baud, bytesize=8, parity=link.parity,
                stopbits=link.stop, timeout=self.timeout, write_timeout=self.timeout,
                exclusive=True)
            ser.inter_byte_timeout = getattr(self._client, "inter_byte_timeout", 0) or None
        except Exception as e:  # pyserial also lets termios.error through
            if ser is not None:
                ser.close()
            raise _serial_error(link, e) from None
        self._client.socket = ser

    def close(self) -> None:
        """Close the link."""
        self._client.close()

    def __enter__(self) -> "Sensor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- requests

    def _where(self) -> str:
        return f"slave {self.slave} on {self.link}"

    def _request(self, what: str, method: str, *args, **kw):
        from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

        self.open()
        try:
            rsp = getattr(self._client, method)(*args, device_id=self.slave, **kw)
        except ModbusIOException as e:
            if self.link.kind == "tcp":
                self._client.close()  # a late reply must not answer the next request
            if "no response" in str(e).lower():
                raise ModbusError(f"no reply from {self._where()} within {self.timeout:g} s "
                                  f"({what})") from None
            raise ModbusError(f"bad reply from {self._where()} ({what}): {e}") from None
        except ConnectionException:
            self._client.close()
            raise ConnectionLost(f"lost the connection to {self.link} with no reply from "
                                 f"slave {self.slave} ({what})") from None
        except ModbusException as e:
            raise ModbusError(f"{what} on {self._where()}: {e}") from None
        except OSError as e:  # the peer reset or closed the link, the device went away
            self._client.close()
            raise ConnectionLost(f"lost the connection to {self.link} ({e.strerror or e}) with "
                                 f"no reply from slave {self.slave} ({what})") from None
        if rsp is None:
            raise ModbusError(f"no reply from {self._where()} ({what})")
        if rsp.isError():
            code = getattr(rsp, "exception_code", None)
            raise ModbusError(f"{exception_text(code)} {what} ({self._where()})", code=code)
        return rsp

    def _read_words(self, addr: int, count: int, what: str) -> List[int]:
        rsp = self._request(what, "read_holding_registers", addr, count=count)
        words = list(rsp.registers)
        if len(words) < count:
            raise ModbusError(f"short reply from {self._where()} ({what}): "
                              f"{len(words)} of {count} registers")
        return words[:count]

    def read_block(self) -> List[int]:
        """The raw measurement block, BLOCK_WORDS words from BLOCK_START, in one
        request (function 03): one latched frame."""
        return self._read_words(BLOCK_START, BLOCK_WORDS, "reading the measurement block, "
                                f"registers {BLOCK_START}..{BLOCK_START + BLOCK_WORDS - 1}")

    def unit(self) -> int:
        """The code in register unit (one request)."""
        return self.get("unit")

    def read(self) -> dict:
        """One reading: the measurement block in one request, decoded in host
        units (decode_block: position and velocity scaled by the unit latched
        with them in the block; a sensor of map version 1, whose block has no
        unit, costs one more request for register unit)."""
        words = self.read_block()
        at = BY_NAME["map_version"].addr - BLOCK_START
        return decode_block(words, None if words[at] >= 2 else self.unit())

    def get(self, name: str) -> int:
        """The raw value of register NAME (one request, function 03)."""
        reg = lookup(name)
        span = f"{reg.addr}" if reg.words == 1 else f"{reg.addr}..{reg.addr + reg.words - 1}"
        return decode(name, self._read_words(reg.addr, reg.words,
                                             f"reading {name}, register {span}"))

    def get_config(self) -> Dict[str, int]:
        """Every configuration (rw) register by name, raw values, in one request."""
        words = self._read_words(CONFIG_START, CONFIG_WORDS,
                                 f"reading the configuration, registers {CONFIG_START}.."
                                 f"{CONFIG_START + CONFIG_WORDS - 1}")
        out = {}
        for reg in _CONFIG_REGS:
            off = reg.addr - CONFIG_START
            out[reg.name] = decode(reg.name, words[off:off + reg.words])
        return out

    def set(self, name: str, value: int) -> None:
        """Write VALUE (raw, the map's unit) to register NAME after checking it
        against the map: function 06 for one word, 16 for more (high word first)."""
        self.set_many({name: value})

    def set_config(self, values: Mapping[str, int]) -> None:
        """Write every configuration register in ONE write (function 16,
        registers CONFIG_START.., passing over register command with 0, "no
        command"), which the sensor applies whole or not at all: VALUES (raw,
        by name) must name every configuration (rw) register."""
        missing = [r.name for r in _CONFIG_REGS if r.name not in values]
        if missing:
            raise ModbusUsageError("a whole configuration needs every register: "
                                   + ", ".join(missing) + " missing")
        words = [0] * CONFIG_WORDS
        for reg in _CONFIG_REGS:
            off = reg.addr - CONFIG_START
            words[off:off + reg.words] = encode(reg.name, values[reg.name])
        for addr in range(CONFIG_START, CONFIG_START + CONFIG_WORDS):
            reg = next((r for r in REGISTERS if r.addr <= addr < r.addr + r.words), None)
            if reg is None or reg.access == "r":
                raise ModbusUsageError(f"register {addr} lies inside the configuration but "
                                       "cannot be written: no single write covers it")
        self._request(f"writing the whole configuration, registers {CONFIG_START}.."
                      f"{CONFIG_START + CONFIG_WORDS - 1}", "write_registers", CONFIG_START,
                      words)

    def set_many(self, values: Mapping[str, int]) -> None:
        """Write several registers. All are checked first (nothing is sent if
        one is bad); registers at adjacent addresses go in one write (function
        16, as tape_degree and tape_id must), a lone one-word register with
        function 06. The sensor applies a write whole or not at all."""
        items = []
        for name, value in values.items():
            reg = lookup(name)
            if reg.access == "r":
                raise ModbusUsageError(f"{name} is read-only")
            items.append((reg, value, encode(name, value)))
        items.sort(key=lambda it: it[0].addr)
        groups: List[list] = []
        for it in items:
            if groups and groups[-1][-1][0].addr + groups[-1][-1][0].words == it[0].addr:
                groups[-1].append(it)
            else:
                groups.append([it])
        written: List[str] = []
        for group in groups:
            what = "writing " + ", ".join(f"{r.name}={v}" for r, v, _ in group)
            words = [w for _, _, ws in group for w in ws]
            try:
                if len(words) == 1:
                    self._request(what, "write_register", group[0][0].addr, words[0])
                else:
                    self._request(what, "write_registers", group[0][0].addr, words)
            except ModbusError as e:
                if written:
                    raise ModbusError(f"{e}; {', '.join(written)} had been written",
                                      e.code) from None
                raise
            written += [f"{r.name}={v}" for r, v, _ in group]

    def command(self, name: str) -> None:
        """Send command NAME (save, defaults, preset): its magic value to
        register command with function 06."""
        reg = BY_NAME["command"]
        magic = {nm: code for code, nm in reg.names}
        if name not in magic:
            raise ModbusUsageError(f"no command {name!r} (commands: {', '.join(magic)})")
        what = f"sending command {name}, {reg.name}={magic[name]:#06x}"
        try:
            self._request(what, "write_register", reg.addr, magic[name])
        except ModbusError as e:
            if name == "preset" and e.code == 0x04:
                raise ModbusError(f"{e}: no valid reading to preset from", e.code) from None
            raise

    def preset(self, position_um: Optional[int] = None) -> int:
        """Make the current valid reading show POSITION_UM (um; default: the
        preset register as it is): write preset, send command preset, return
        the offset (um) the sensor set."""
        if position_um is not None:
            self.set("preset", position_um)
        self.command("preset")
        return self.get("offset")

    # -- identification

    def device_identification(self) -> Dict[str, str]:
        """Function 43/14 (read device identification): the objects by name
        (vendor_name, product_code, revision, and with the regular category
        vendor_url, product_name, model_name, user_application_name; others
        as object_0xNN), following "more follows" replies. Asks for the
        regular category and falls back to basic on an exception reply."""
        out: Dict[str, str] = {}
        for read_code in (2, 1):
            object_id, more = 0, True
            try:
                for _ in range(16):
                    rsp = self._request(f"reading device identification, function 43/14 "
                                        f"category {read_code}", "read_device_information",
                                        read_code=read_code, object_id=object_id)
                    for oid, val in rsp.information.items():
                        vals = val if isinstance(val, list) else [val]
                        text = " ".join(v.decode("utf-8", "replace") if isinstance(v, bytes)
                                        else str(v) for v in vals)
                        out[_OBJECT_NAMES.get(oid, f"object_0x{oid:02X}")] = text
                    more = bool(rsp.more_follows) and rsp.next_object_id != object_id
                    if not more:
                        break
                    object_id = rsp.next_object_id
                out["conformity"] = f"0x{rsp.conformity:02X}"
                return out
            except ModbusError as e:
                if e.code not in (0x02, 0x03) or read_code == 1:
                    raise
        return out

    def report_server_id(self) -> dict:
        """Function 17 (report server ID): server_id (the first byte, hex),
        run (the run indicator: True for 0xFF), additional (the rest, as
        text; libmodbus sends "LMB" and its version) and raw (hex)."""
        rsp = self._request("reporting server ID, function 17", "report_device_id")
        raw = getattr(rsp, "raw", b"") or bytes(rsp.identifier)
        return {
            "server_id": f"0x{raw[0]:02X}" if raw else None,
            "run": (raw[1] == 0xFF) if len(raw) > 1 else None,
            "additional": raw[2:].decode("ascii", "replace"),
            "raw": raw.hex(),
        }

    def settings(self) -> dict:
        """Registers map_version .. active_stop in one request: the map and
        firmware versions and the line settings the sensor runs with
        (active_slave, active_baud in baud, 0 on TCP, active_parity code,
        active_stop), decoded as in decode_block()."""
        first, last = BY_NAME["map_version"], BY_NAME["active_stop"]
        words = self._read_words(first.addr, last.addr + last.words - first.addr,
                                 f"reading registers {first.addr}..{last.addr}")
        block = [0] * BLOCK_WORDS
        block[first.addr - BLOCK_START:last.addr + last.words - BLOCK_START] = words
        dec = decode_block(block, 0)
        return {reg.name: dec[reg.name] for reg in REGISTERS
                if first.addr <= reg.addr <= last.addr}

    def identify(self) -> dict:
        """What the sensor says it is: 43/14 device identification, 17 report
        server ID (each an {"error": ...} if refused with an exception reply)
        and registers map_version .. active_stop (one request), with a
        warning when the map version differs from the host's (MAP_VERSION)."""
        out: dict = {"link": str(self.link), "slave": self.slave}
        for key, fn in (("device_identification", self.device_identification),
                        ("server_id", self.report_server_id)):
            try:
                out[key] = fn()
            except ModbusError as e:
                if e.code is None:
                    raise
                out[key] = {"error": str(e)}
        out.update(self.settings())
        if out["map_version"] != MAP_VERSION:
            out["warning"] = (f"the sensor's register map is version {out['map_version']}, "
                              f"these tools know version {MAP_VERSION}")
        return out


def connect(target: str, *, slave: int = 1, baud: int = 19200, parity: str = "E",
            stop: int = 1, timeout: float = 1.0, retries: int = 0) -> Sensor:
    """Open the sensor at TARGET: a serial device (Modbus RTU, BAUD bit/s,
    8 data bits, PARITY E/O/N, STOP bits; the Modbus default is 19200 8E1) or
    ``tcp:HOST:PORT`` / ``HOST:PORT`` (Modbus TCP; the line settings are
    ignored). SLAVE is the RTU address or TCP unit identifier (1..247).
    Each request waits TIMEOUT s for its reply and is sent again up to
    RETRIES times. Raises ModbusUsageError for bad settings and ModbusError
    when the device or connection cannot be opened."""
    link = parse_target(target, baud=baud, parity=parity, stop=stop)
    if isinstance(slave, bool) or not isinstance(slave, int) or not 1 <= slave <= 247:
        raise ModbusUsageError(f"slave address must be 1..247 (got {slave})")
    if not (isinstance(timeout, (int, float)) and 0 < timeout <= 60):
        raise ModbusUsageError(f"timeout must be in (0, 60] s (got {timeout})")
    if not 0 <= retries <= 10:
        raise ModbusUsageError(f"retries must be 0..10 (got {retries})")
    serial_cls, tcp_cls, _ = _pymodbus()
    if link.kind == "tcp":
        client = tcp_cls(link.address, port=link.port, timeout=timeout, retries=retries)
    else:
        client = serial_cls(link.address, baudrate=link.baud, bytesize=8, parity=link.parity,
                            stopbits=link.stop, timeout=timeout, retries=retries)
    sensor = Sensor(client, link, slave=slave, timeout=timeout)
    sensor.open()
    return sensor
