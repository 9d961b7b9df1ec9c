"""``plim read|monitor|config|scan|identify``: plim-sensor over Modbus RTU or TCP.

    plim read TARGET                       one reading as one JSON line
    plim monitor TARGET [--interval S] [--count N] [--plot]
    plim config get TARGET [NAME...]       name=value lines, as config set takes them
    plim config set TARGET NAME=VALUE...   checked against the map, then written
    plim config dump TARGET FILE           the whole configuration, with units as comments
    plim config load TARGET FILE [--save]  checked line by line, then written in one request
    plim config save|defaults TARGET
    plim config preset TARGET [POSITION_UM]
    plim scan PORT [--baud 19200,9600] [--parity E,N,O] [--slaves 1-247]
    plim identify TARGET                   43/14, 17 and the map version, as JSON

TARGET is a serial device (Modbus RTU: --baud, --parity, --stop; the
Modbus default 19200 8E1) or tcp:HOST:PORT, e.g. for a sensor started as
``build/bin/plim-sensor --port /dev/ttyUSB0 --baud 19200 --parity E --stop 1
--slave 1 --source profiles:FILE`` or ``... --tcp 127.0.0.1:1502``.
Register names, units and ranges: docs/registers.md.

Exit status 0 on success, 1 when a request failed (no reply, an exception
reply, a device or connection that cannot be opened; one line on standard
error), 2 for bad arguments (found before anything is sent).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from typing import Dict, List, Optional, TextIO

from . import modbus as mb
from .argtypes import float_arg as _float, int_arg as _int
from .modbus import ModbusError, ModbusUsageError
from .registers import BY_NAME

__all__ = ["ModbusError", "ModbusUsageError", "register", "cmd_read", "cmd_monitor",
           "cmd_config", "cmd_scan", "cmd_identify", "dump_text", "parse_dump", "assignment"]

_EPILOG = __doc__.split("\n\n", 2)[2]


# ------------------------------------------------------------------ options


def _link_args(p: argparse.ArgumentParser, target: bool = True, retries: bool = True) -> None:
    if target:
        p.add_argument("target", metavar="TARGET",
                       help="serial device (Modbus RTU), or tcp:HOST:PORT (Modbus TCP)")
    p.add_argument("--slave", type=_int, default=1,
                   help="slave address / TCP unit identifier, 1..247 (default 1)")
    p.add_argument("--baud", type=_int, default=19200, help="serial: bit/s (default 19200)")
    p.add_argument("--parity", type=str.upper, choices=("E", "O", "N"), default="E",
                   help="serial: parity (default E)")
    p.add_argument("--stop", type=_int, choices=(1, 2), default=1,
                   help="serial: stop bits (default 1)")
    p.add_argument("--timeout", type=_float, default=1.0,
                   help="seconds to wait for each reply (default 1.0)")
    if retries:
        p.add_argument("--retries", type=_int, default=0,
                       help="send a request again this often when no reply comes (default 0)")


def _connect(args) -> mb.Sensor:
    return mb.connect(args.target, slave=args.slave, baud=args.baud, parity=args.parity,
                      stop=args.stop, timeout=args.timeout, retries=args.retries)


def register(subparsers) -> None:
    """Add the Modbus subcommands to the ``plim`` parser."""
    fmt = argparse.RawDescriptionHelpFormatter

    p = subparsers.add_parser(
        "read", help="one reading from a plim-sensor (Modbus), as one JSON line",
        description="Read the measurement block (registers 0..45) in one request and print "
                    "it as one JSON line in host units: position and velocity in mm and "
                    "mm/s (null position while not valid), status bit names, ppb and "
                    "lateral in px, angle in deg, timestamp in us, counters.",
        epilog=_EPILOG, formatter_class=fmt)
    _link_args(p)
    p.set_defaults(func=cmd_read)

    p = subparsers.add_parser(
        "monitor", help="poll a plim-sensor and show a live table (and plot)",
        description="Poll the measurement block and print one line per poll: host time, "
                    "position mm, quality %, status bits, bits, errors, ppb px, frame. "
                    "A poll without a reply prints the error and polling goes on. "
                    "Exit status 1 if any poll failed.",
        epilog=_EPILOG, formatter_class=fmt)
    _link_args(p)
    p.add_argument("--interval", type=_float, default=0.2,
                   help="seconds between polls (default 0.2)")
    p.add_argument("--count", type=_int, default=0,
                   help="stop after this many polls (default 0: until Ctrl-C)")
    p.add_argument("--plot", action="store_true",
                   help="also plot position over time (matplotlib; needs a display)")
    p.set_defaults(func=cmd_monitor)

    p = subparsers.add_parser(
        "config", help="get, set, dump, load, save or reset a plim-sensor's configuration",
        description="The configuration registers (100..118, docs/registers.md) as "
                    "name=value, in one form for every action: values in the register's "
                    "unit (hold_ms in ms, offset in um) but baud in baud, and coded registers "
                    "by name (parity=even, unit=0.01mm, direction=inverted; numbers are taken "
                    "too). What 'get' prints, 'set' takes back; what 'dump' writes, 'load' "
                    "takes back. Changes are not kept over a restart until 'plim config "
                    "save'; slave, baud, parity and stop take effect at restart.",
        epilog=_EPILOG, formatter_class=fmt)
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    csub.required = True
    q = csub.add_parser("get", help="print registers as name=value (as 'set' takes them)")
    _link_args(q)
    q.add_argument("names", nargs="*", metavar="NAME",
                   help="registers to read (default: every configuration register, "
                        "in one request)")
    q = csub.add_parser("set", help="write registers NAME=VALUE (all checked first)")
    _link_args(q)
    q.add_argument("assignments", nargs="+", metavar="NAME=VALUE",
                   help="e.g. hold_ms=200 parity=even baud=9600 offset=-1500")
    q = csub.add_parser("dump", help="back up the whole configuration to FILE (- for standard "
                                     "output), with units and meanings as comments")
    _link_args(q)
    q.add_argument("file", metavar="FILE")
    q.add_argument("--force", action="store_true", help="write over an existing FILE")
    q = csub.add_parser("load", help="restore a configuration from FILE (as 'dump' writes it): "
                                     "every line checked first, then one write of all")
    _link_args(q)
    q.add_argument("file", metavar="FILE")
    q.add_argument("--save", action="store_true", help="also save it on the sensor")
    q.add_argument("--force", action="store_true",
                   help="load a file of another register map version")
    csub.add_parser("save", help="save the configuration on the sensor (command save)")
    csub.add_parser("defaults", help="restore the defaults (command defaults; not saved)")
    q = csub.add_parser("preset", help="make the current reading show POSITION_UM "
                                       "(command preset; sets offset)")
    _link_args(q)
    q.add_argument("position_um", nargs="?", type=_int, metavar="POSITION_UM",
                   help="the position, um (default: register preset as it is)")
    for name in ("save", "defaults"):
        _link_args(csub.choices[name])
    p.set_defaults(func=cmd_config)

    p = subparsers.add_parser(
        "scan", help="find plim-sensors on a serial line (baud rates, parities, addresses)",
        description="Read registers 40..45 (map version and the line settings in use) at "
                    "each baud rate, parity and slave address, and print every sensor that "
                    "answers, once, with the settings it says it runs with. On tcp:HOST:PORT "
                    "only the unit identifiers are tried. A progress bar (on a terminal) and "
                    "a summary go to standard error. At 19200 baud the 247 addresses take "
                    "about 13 s; every baud rate and parity, about 10 minutes (docs/sensor.md). "
                    "Exit status 0 if a sensor was found, 1 if none, 130 on Ctrl-C.",
        formatter_class=fmt)
    p.add_argument("target", metavar="PORT", help="serial device (or tcp:HOST:PORT)")
    p.add_argument("--baud", default="19200,9600,38400,57600,115200,4800,2400,1200",
                   help="baud rates to try, comma separated (default: all the sensor "
                        "supports, 19200 first)")
    p.add_argument("--parity", default="E,N,O", help="parities to try (default E,N,O)")
    p.add_argument("--stop", type=_int, choices=(1, 2), default=1,
                   help="stop bits (default 1)")
    p.add_argument("--slaves", default="1-247",
                   help="addresses to try, e.g. 1-247 or 1,2,10-20 (default 1-247)")
    p.add_argument("--timeout", type=_float, default=0.05,
                   help="seconds to wait for each reply; at low baud rates at least the time "
                        "the frames take (default 0.05)")
    p.set_defaults(func=cmd_scan)

    p = subparsers.add_parser(
        "identify", help="what a plim-sensor says it is (43/14, 17, map version), as JSON",
        description="Device identification (function 43/14), report server ID (17) and "
                    "registers map_version .. active_stop, as JSON.",
        epilog=_EPILOG, formatter_class=fmt)
    _link_args(p)
    p.set_defaults(func=cmd_identify)


# ------------------------------------------------------------------ read, identify


def cmd_read(args, out: TextIO) -> int:
    with _connect(args) as sensor:
        reading = sensor.read()
    out.write(json.dumps(reading) + "\n")
    return 0


def cmd_identify(args, out: TextIO) -> int:
    with _connect(args) as sensor:
        info = sensor.identify()
    out.write(json.dumps(info, indent=2) + "\n")
    if "warning" in info:
        print(f"plim identify: warning: {info['warning']}", file=sys.stderr)
    return 0


# ------------------------------------------------------------------ monitor

_UNIT_DECIMALS = {name: max(0, -math.floor(math.log10(mb.UNIT_MM[code])))
                  for code, name in BY_NAME["unit"].names}
_HEADER = (f"{'time':<12}  {'position_mm':>12}  {'q%':>3}  {'status':<22}  "
           f"{'bits':>4}  {'err':>3}  {'ppb_px':>6}  {'frame':>8}")


def format_row(when: float, r: dict) -> str:
    """One monitor line for reading R taken at host time WHEN (time.time())."""
    stamp = time.strftime("%H:%M:%S", time.localtime(when)) + f".{int(when % 1 * 1000):03d}"
    pos = "-" if r["position"] is None else f"{r['position']:.{_UNIT_DECIMALS[r['unit']]}f}"
    status = ",".join(r["status"]) or "-"
    return (f"{stamp:<12}  {pos:>12}  {r['quality']:>3}  {status:<22}  {r['bits']:>4}  "
            f"{r['errors']:>3}  {r['ppb']:>6.2f}  {r['frame']:>8}")


class _Plot:
    """A live matplotlib plot of position against time (only with a display)."""

    NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}

    def __init__(self):
        import matplotlib.pyplot as plt

        self.plt = plt
        self.t: List[float] = []
        self.y: List[float] = []
        self.fig, self.ax = plt.subplots(num="plim monitor")
        (self.line,) = self.ax.plot([], [], ".-", lw=1)
        self.ax.set_xlabel("time, s")
        self.ax.set_ylabel("position, mm")
        plt.ion()
        plt.show(block=False)

    @classmethod
    def unavailable(cls) -> Optional[str]:
        """Why a live plot cannot be shown, or None if it can."""
        if sys.platform.startswith(("linux", "freebsd", "openbsd")) and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return "no display (DISPLAY and WAYLAND_DISPLAY are not set)"
        try:
            import matplotlib
            import matplotlib.pyplot  # noqa: F401  (picks the backend)
        except ImportError:
            return "matplotlib is not installed (pip install 'plim[vision]')"
        backend = str(matplotlib.get_backend()).lower()
        if backend in cls.NON_INTERACTIVE or backend.startswith("module://"):
            return f"matplotlib has no interactive backend here (backend {backend})"
        return None

    def add(self, t: float, position: Optional[float], title: str) -> bool:
        """Add a point (None: a gap); False once the window was closed."""
        if not self.plt.fignum_exists(self.fig.number):
            return False
        self.t.append(t)
        self.y.append(float("nan") if position is None else position)
        self.line.set_data(self.t, self.y)
        self.ax.relim()
        self.ax.autoscale_view()
        self.ax.set_title(title, fontsize=9)
        self.plt.pause(0.001)
        return True


def cmd_monitor(args, out: TextIO) -> int:
    if not args.interval > 0:
        raise ModbusUsageError(f"--interval must be greater than 0 (got {args.interval:g})")
    if args.count < 0:
        raise ModbusUsageError(f"--count must be 0 or more (got {args.count})")
    plot = None
    if args.plot:
        why = _Plot.unavailable()
        if why:
            print(f"plim monitor: --plot: {why}; showing the table only", file=sys.stderr)
        else:
            plot = _Plot()
    failed = 0
    with _connect(args) as sensor:
        out.write(f"# {sensor.link}, slave {sensor.slave}\n{_HEADER}\n")
        out.flush()
        start = time.monotonic()
        n = 0
        try:
            while args.count == 0 or n < args.count:
                if n:
                    time.sleep(max(0.0, start + n * args.interval - time.monotonic()))
                n += 1
                when = time.time()
                try:
                    r = sensor.read()
                except ModbusError as e:
                    failed += 1
                    stamp = time.strftime("%H:%M:%S", time.localtime(when))
                    out.write(f"{stamp}.{int(when % 1 * 1000):03d}  error: {e}\n")
                    out.flush()
                    continue
                out.write(format_row(when, r) + "\n")
                out.flush()
                if plot is not None and not plot.add(
                        time.monotonic() - start, r["position"],
                        f"{r['position']} mm  q {r['quality']} %  {','.join(r['status'])}"):
                    break
        except KeyboardInterrupt:
            pass
    if failed:
        print(f"plim monitor: {failed} of {n} polls failed", file=sys.stderr)
        return 1
    return 0


# ------------------------------------------------------------------ config


def unit_note(name: str) -> str:
    """The unit or meaning of register NAME's text form, for a comment:
    ``ms``, ``baud``, ``none | odd | even``."""
    reg = mb.lookup(name)
    if reg.names:
        return " | ".join(nm for _, nm in reg.names)
    factor, unit = mb.host_scale(reg)
    return "" if unit in ("-", "code") else unit


def first_sentence(doc: str) -> str:
    """The first sentence of a register's description, without its full
    stop: it ends at the first "." outside parentheses that ends the text
    or is followed by a space and a capital letter, so that "(1200 ..
    115200)" or "docs/detector.md" stay whole."""
    depth = 0
    for i, c in enumerate(doc):
        if c == "(":
            depth += 1
        elif c == ")":
            depth = max(depth - 1, 0)
        elif c == "." and depth == 0:
            rest = doc[i + 1:]
            if not rest.strip() or (rest[:1] == " " and rest[1:2].isupper()):
                return doc[:i]
    return doc.rstrip(".")


def assignment(name: str, raw: int) -> str:
    """``name=value`` as ``config set`` and ``config load`` take it back."""
    return f"{name}={mb.value_text(name, raw)}"


def _parse_assignments(items: List[str], where=lambda i: "") -> Dict[str, int]:
    """NAME=VALUE items (text forms, parse_value) to raw values by name;
    WHERE(i) names the place of item i in an error (a file's line)."""
    values: Dict[str, int] = {}
    for i, item in enumerate(items):
        name, eq, text = item.partition("=")
        name = name.strip()
        try:
            if not eq or not name:
                raise ModbusUsageError(f"{item!r}: expected NAME=VALUE, e.g. hold_ms=200")
            reg = mb.lookup(name)
            if reg.access != "rw":
                raise ModbusUsageError(f"{name} is {'read-only' if reg.access == 'r' else 'a command'}"
                                       " (not a configuration register)")
            if name in values:
                raise ModbusUsageError(f"{name} is given twice")
            values[name] = mb.parse_value(name, text)
        except ModbusUsageError as e:
            raise ModbusUsageError(f"{where(i)}{e}") from None
    return values


_AT_RESTART = ("slave", "baud", "parity", "stop")


def _not_saved(action: str, names) -> None:
    later = [n for n in names if n in _AT_RESTART]
    print(f"plim config {action}: written, not saved ('plim config save' keeps it)"
          + (f"; {', '.join(later)} take effect at restart" if later else ""), file=sys.stderr)


def dump_text(sensor: mb.Sensor) -> str:
    """The whole configuration as a file ``config load`` takes back: a
    header of comments (where from, when, the map and firmware versions),
    then ``name=value  # unit: what it is`` per configuration register."""
    config = sensor.get_config()
    info = sensor.settings()
    lines = [f"# plim-sensor configuration: slave {sensor.slave} on {sensor.link}, "
             f"{time.strftime('%Y-%m-%d %H:%M:%S')}",
             f"# map_version={info['map_version']} firmware_version={info['firmware_version']}",
             "# name=value as 'plim config set' takes it; 'plim config load TARGET FILE' "
             "writes it back", ""]
    width = max(len(assignment(n, v)) for n, v in config.items())
    for name, raw in config.items():
        note = unit_note(name)
        doc = first_sentence(mb.lookup(name).doc)
        lines.append(f"{assignment(name, raw):<{width}}  # {note + ': ' if note else ''}{doc}")
    return "\n".join(lines) + "\n"


def parse_dump(text: str, path: str) -> Dict[str, int]:
    """A configuration file (dump_text) to raw values by name, every line
    checked against the map first; errors name the file and the line."""
    items, lineno = [], []
    for i, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].strip()
        if body:
            items.append(body)
            lineno.append(i)
    if not items:
        raise ModbusUsageError(f"{path}: no name=value line")
    return _parse_assignments(items, where=lambda k: f"{path}: line {lineno[k]}: ")


def _dump_version(text: str) -> Optional[int]:
    for line in text.splitlines():
        m = re.match(r"#.*\bmap_version=(\d+)", line)
        if m:
            return int(m.group(1))
    return None


def cmd_config(args, out: TextIO) -> int:
    action = args.config_command
    if action == "get":
        for name in args.names:
            mb.lookup(name)
        with _connect(args) as sensor:
            if args.names:
                values = {name: sensor.get(name) for name in args.names}
            else:
                values = sensor.get_config()
        for name, raw in values.items():
            out.write(assignment(name, raw) + "\n")
        return 0
    if action == "set":
        values = _parse_assignments(args.assignments)
        with _connect(args) as sensor:
            sensor.set_many(values)
        for name, raw in values.items():
            out.write(assignment(name, raw) + "\n")
        _not_saved("set", values)
        return 0
    if action == "dump":
        with _connect(args) as sensor:
            text = dump_text(sensor)
        if args.file == "-":
            out.write(text)
            return 0
        if os.path.exists(args.file) and not args.force:
            raise ModbusUsageError(f"{args.file} exists (--force writes over it)")
        try:
            with open(args.file, "w", encoding="utf-8") as f:
                f.write(text)
        except OSError as e:
            raise ModbusError(f"cannot write {args.file}: {e.strerror or e}") from None
        print(f"plim config dump: {len(text.splitlines()) - 4} registers written to {args.file}",
              file=sys.stderr)
        return 0
    if action == "load":
        try:
            with open(args.file, encoding="utf-8") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as e:
            raise ModbusUsageError(f"cannot read {args.file}: "
                                   f"{getattr(e, 'strerror', None) or e}") from None
        values = parse_dump(text, args.file)
        version = _dump_version(text)
        with _connect(args) as sensor:
            if version is not None and version != sensor.settings()["map_version"] \
                    and not args.force:
                raise ModbusUsageError(f"{args.file} is of register map version {version}, the "
                                       "sensor's is another (--force loads it all the same)")
            whole = sensor.get_config()
            whole.update(values)
            sensor.set_config(whole)  # one write of every configuration register: all or nothing
            if args.save:
                sensor.command("save")
        for name, raw in values.items():
            out.write(assignment(name, raw) + "\n")
        if args.save:
            print(f"plim config load: {len(values)} registers written and saved", file=sys.stderr)
        else:
            _not_saved("load", values)
        return 0
    if action == "preset":
        if args.position_um is not None:
            mb.check("preset", args.position_um)
        with _connect(args) as sensor:
            offset = sensor.preset(args.position_um)
        out.write(assignment("offset", offset) + "\n")
        return 0
    with _connect(args) as sensor:  # save, defaults
        sensor.command(action)
    out.write("saved\n" if action == "save" else
              "defaults restored (not saved: 'plim config save' keeps them)\n")
    return 0


# ------------------------------------------------------------------ scan


def parse_slaves(text: str) -> List[int]:
    """Addresses from ``1-247`` or ``1,2,10-20`` (each 1..247, in the order given)."""
    out: List[int] = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            a = int(lo, 0)
            b = int(hi, 0) if dash else a
        except ValueError:
            raise ModbusUsageError(f"--slaves: {part!r} is not an address or a range "
                                   "like 1-247") from None
        if not (1 <= a <= 247 and 1 <= b <= 247 and a <= b):
            raise ModbusUsageError(f"--slaves: {part.strip()} is outside 1..247")
        out += [s for s in range(a, b + 1) if s not in out]
    return out


def _parse_list(option: str, text: str, allowed=None, conv=str) -> list:
    out = []
    for part in text.split(","):
        try:
            v = conv(part.strip())
        except ValueError:
            raise ModbusUsageError(f"{option}: {part.strip()!r} is not valid") from None
        if allowed is not None and v not in allowed:
            raise ModbusUsageError(f"{option}: {part.strip()!r} is not one of "
                                   + ", ".join(map(str, allowed)))
        if v not in out:
            out.append(v)
    return out


class _Progress:
    """A one-line progress bar on standard error (a terminal only)."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.done = max(1, total), enabled, 0
        self.t0 = time.monotonic()

    def step(self, what: str, found: int) -> None:
        self.done += 1
        if not self.enabled:
            return
        frac = self.done / self.total
        bar = "#" * int(frac * 24) + "." * (24 - int(frac * 24))
        el = time.monotonic() - self.t0
        left = el / frac - el if frac > 0 else 0.0
        print(f"\r  [{bar}] {frac:4.0%}  {what:<24}  found {found}  "
              f"{int(left) // 60}:{int(left) % 60:02d} left ", end="", file=sys.stderr, flush=True)

    def clear(self) -> None:
        if self.enabled:
            print("\r" + " " * 79 + "\r", end="", file=sys.stderr, flush=True)


def _scan_line(link: mb.Link, slave: int, info: dict) -> str:
    """What scan prints for a sensor: its address and the line settings it
    says it runs with (registers active_*), which a pseudo-terminal or a
    lenient UART may answer at other settings too."""
    if link.kind == "tcp":
        where = f"target={link}"
    else:
        parity = "NOE"[info["active_parity"]] if info["active_parity"] in (0, 1, 2) else "?"
        where = f"baud={info['active_baud']} parity={parity} stop={info['active_stop']}"
    return f"slave={slave} {where} map_version={info['map_version']}"


def scan_settings(link: mb.Link, baud: str, parity: str) -> List[tuple]:
    """The line settings a scan tries, (baud, parity) pairs, from the
    comma-separated lists BAUD and PARITY (one pair, (0, "E"), on TCP)."""
    if link.kind == "tcp":
        return [(0, "E")]
    bauds = _parse_list("--baud", baud, conv=lambda t: int(t, 0))
    for b in bauds:
        if not 50 <= b <= 4_000_000:
            raise ModbusUsageError(f"--baud: {b} is outside 50..4000000")
    parities = _parse_list("--parity", parity.upper(), allowed=("E", "O", "N"))
    return [(b, p) for b in bauds for p in parities]


def scan_bus(target: str, lines: List[tuple], slaves: List[int], *, stop: int = 1,
             timeout: float = 0.05, step=None, note=None):
    """Find plim-sensors: at each line setting of LINES (scan_settings) read
    registers 40..45 of each address of SLAVES. Yields (line, where) once
    per sensor, LINE as ``plim scan`` prints it (_scan_line), WHERE the
    setting it first answered at ("" on TCP). STEP(what) is called before
    each address; NOTE(kind, text, value) says what else happened: "line"
    (the link at a line setting opened; VALUE: the reply timeout, s),
    "skipped" (a setting it could not open: VALUE addresses not tried),
    "refused" (an address answering with an exception no plim-sensor sends)."""
    link = mb.parse_target(target)
    step = step or (lambda what: None)
    note = note or (lambda kind, text, value=0: None)
    found = set()
    for baud, parity in lines:
        wait = (timeout if link.kind == "tcp" else
                max(timeout, mb.reply_timeout(baud, words=6)))
        try:
            sensor = mb.connect(target, baud=baud or 19200, parity=parity, stop=stop,
                                timeout=wait)
        except ModbusError as e:
            if link.kind == "tcp" or "line settings" not in str(e):
                raise
            note("skipped", f"skipped: {e}", len(slaves))  # e.g. a pty and parity E
            continue
        where = "" if link.kind == "tcp" else f"{baud} 8{parity}{stop}"
        note("line", str(sensor.link), wait)
        with sensor:
            for slave in slaves:
                step(f"{where} slave {slave}".strip())
                sensor.slave = slave
                try:
                    info = sensor.settings()
                except ModbusError as e:
                    if e.code is not None and e.code not in (0x0A, 0x0B):
                        note("refused", f"slave {slave} at {sensor.link} answers with "
                                        f"{mb.exception_text(e.code)}: not a plim-sensor?")
                    continue
                line = _scan_line(link, slave, info)
                if line in found:  # the same sensor, answering at other settings too
                    continue
                found.add(line)
                yield line, where


def cmd_scan(args, out: TextIO) -> int:
    slaves = parse_slaves(args.slaves)
    if not 0 < args.timeout <= 10:
        raise ModbusUsageError(f"--timeout must be in (0, 10] s (got {args.timeout:g})")
    link = mb.parse_target(args.target)
    lines = scan_settings(link, args.baud, args.parity)
    progress = _Progress(len(lines) * len(slaves), sys.stderr.isatty())
    found: Dict[str, str] = {}  # what scan printed -> the settings it answered at
    t0 = time.monotonic()
    tried = 0

    def note(kind: str, text: str, value=0) -> None:
        nonlocal tried
        if kind == "skipped":
            print(f"plim scan: {text}", file=sys.stderr)
            progress.done += value
        elif kind == "line":
            tried += 1
            if not progress.enabled:
                print(f"plim scan: {text}, slaves {args.slaves}, {value:.3g} s each",
                      file=sys.stderr, flush=True)
        else:
            progress.clear()
            print(f"plim scan: {text}", file=sys.stderr)

    try:
        for line, where in scan_bus(args.target, lines, slaves, stop=args.stop,
                                    timeout=args.timeout,
                                    step=lambda what: progress.step(what, len(found)),
                                    note=note):
            found[line] = where
            progress.clear()
            out.write(line + "\n")
            out.flush()
    except KeyboardInterrupt:
        progress.clear()
        print(f"plim scan: interrupted after {time.monotonic() - t0:.1f} s; "
              f"{len(found)} sensor(s) found so far", file=sys.stderr)
        return 130
    progress.clear()
    took = time.monotonic() - t0
    settings = "" if link.kind == "tcp" else f" at {tried} line setting(s)"
    if not found:
        print(f"plim scan: no sensor found on {args.target} ({len(slaves)} addresses{settings}, "
              f"{took:.1f} s)", file=sys.stderr)
        return 1
    print(f"plim scan: {len(found)} sensor(s) found on {args.target} ({len(slaves)} addresses"
          f"{settings}, {took:.1f} s)", file=sys.stderr)
    return 0
