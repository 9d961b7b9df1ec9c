"""The ``plim`` command line (docs/conventions.md section 7).

Each subcommand is a function ``cmd_NAME(args, out) -> int``; ``main(argv)``
parses, checks what the command needs before it starts (the optional
packages it imports, the firmware core library: REQUIREMENTS), dispatches,
and turns every failure into one line on standard error,
``plim COMMAND: error: ...``, never a traceback:

* exit status 2: a bad option value, found before any work (a UsageError,
  a SequenceError for a request outside what a family allows, a
  ModbusUsageError);
* exit status 1: a failure while working (a PlimError: a file that cannot
  be written, a missing package or library; a ModbusError: a request to a
  sensor that failed; any other OSError);
* exit status 130 after Ctrl-C (SIGINT): ``plim COMMAND: interrupted``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Callable, Dict, List, Optional, TextIO, Tuple

from . import __version__
from . import sequence as sq
from . import cmd_live, cmd_modbus, cmd_render, cmd_snapshot, cmd_tape, cmd_verify, cmd_web
from .errors import MissingPackageError, PlimError, UsageError
from .modbus import ModbusError, ModbusUsageError
from .argtypes import add_pitch_options, int_arg as _int

__all__ = ["main", "make_parser", "requirements", "check_requirements", "UsageError"]


def _degree_arg(p: argparse.ArgumentParser, default: Optional[int] = None) -> None:
    p.add_argument("--degree", "-M", type=_int, default=default,
                   required=default is None,
                   help=f"sequence family: degree M, {sq.MIN_DEGREE}..{sq.MAX_DEGREE}"
                        + (f" (default {default})" if default else ""))


# -------------------------------------------------------------- subcommands


def cmd_polys(args, out: TextIO) -> int:
    degree = sq.check_degree(args.degree)
    for ident, poly in enumerate(sq.primitive_polys(degree)):
        out.write(f"{ident}\t0x{int(poly):X}\t{sq.poly_binary(int(poly), degree)}\n")
    return 0


def _sequence_of(args) -> sq.Sequence:
    degree = sq.check_degree(args.degree)
    if args.poly is not None:
        return sq.Sequence(degree, poly=args.poly)
    return sq.Sequence(degree, poly=sq.poly_for_id(degree, args.id), ident=args.id)


def cmd_sequence(args, out: TextIO) -> int:
    seq = _sequence_of(args)
    if args.count < 0:
        raise UsageError(f"--count must be 0 or more (got {args.count})")
    if not 0 <= args.start < seq.period:
        raise UsageError(
            f"--start must be in 0..{seq.period - 1} for degree {seq.degree} "
            f"(got {args.start})")
    bits = seq.window(args.start, args.count)
    out.write(bits.tobytes().translate(bytes.maketrans(b"\x00\x01", b"01")).decode())
    out.write("\n")
    return 0


def false_detection_bound(degree: int, window: int, loaded: int) -> float:
    """Report section 3.5: K (2^M-1) / 2^len, the chance that len random bits
    satisfy one of K loaded polynomials of degree M somewhere."""
    return loaded * ((1 << degree) - 1) / 2.0 ** window


def cmd_families(args, out: TextIO) -> int:
    if not args.pitch_mm > 0:
        raise UsageError(f"{args.pitch_option.split()[0]} must be greater than 0 "
                         f"(got {args.pitch_option.split()[1]})")
    if not 1 <= args.window <= 4096:
        raise UsageError(f"--window must be in 1..4096 bits (got {args.window})")
    w = args.window
    out.write(f"# pitch {args.pitch_mm:g} mm, window len = {w} bits; bound K*(2^M-1)/2^len "
              "(report section 3.5), K = IDs loaded\n")
    out.write("degree\tids\tperiod_bits\tlongest_tape_m\tp_false_K1\tp_false_Kall\n")
    for m in range(sq.MIN_DEGREE, sq.MAX_DEGREE + 1):
        ids = sq.family_size(m)
        n = (1 << m) - 1
        out.write(f"{m}\t{ids}\t{n}\t{n * args.pitch_mm / 1000:.3f}\t"
                  f"{false_detection_bound(m, w, 1):.3g}\t"
                  f"{false_detection_bound(m, w, ids):.3g}\n")
    return 0


# -------------------------------------------------------------- parser


def make_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="plim",
        description="Host tools for the PLIM absolute linear position encoder.")
    ap.add_argument("--version", action="version", version=f"plim {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("polys", help="list the primitive polynomials (IDs) of a family",
                       description="Print one line per ID: ID<TAB>0xHEX<TAB>BINARY "
                                   "(MSB first, as in the report's tables).")
    _degree_arg(p)
    p.set_defaults(func=cmd_polys)

    p = sub.add_parser("sequence", help="print bits of a sequence",
                       description="Print COUNT bits of a sequence from bit START as 0/1 "
                                   "on one line (wrapping at the period).")
    _degree_arg(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--id", type=_int, default=0, help="polynomial ID (default 0)")
    g.add_argument("--poly", type=_int, help="polynomial word instead of an ID, e.g. 0x1002D")
    p.add_argument("--start", type=_int, default=0, help="first bit index (default 0)")
    p.add_argument("--count", type=_int, required=True, help="number of bits")
    p.set_defaults(func=cmd_sequence)

    p = sub.add_parser("families", help="sizes, tape lengths and false-detection bounds",
                       description="Per degree M: the number of IDs, the period, the longest "
                                   "tape at the pitch, and the report's false-detection bound "
                                   "K(2^M-1)/2^len for one ID loaded and for all.")
    add_pitch_options(p, 1.0)
    p.add_argument("--window", type=_int, default=32,
                   help="bits checked, len_check of the report (default 32)")
    p.set_defaults(func=cmd_families)

    cmd_tape.register(sub)
    cmd_render.register(sub)
    cmd_verify.register(sub)
    cmd_live.register(sub)
    cmd_modbus.register(sub)
    cmd_web.register(sub)
    cmd_snapshot.register(sub)
    return ap


# ------------------------------------------------------------ requirements

#: the optional packages: import name -> the extra of host/pyproject.toml
#: that installs it
EXTRAS = {
    "pymodbus": "modbus", "serial": "modbus",
    "cv2": "vision", "matplotlib": "vision",
    "reportlab": "pdf", "drawsvg": "pdf",
    "flask": "web",
}

_MODBUS = ("pymodbus", "serial")


def _tape_needs(a) -> Tuple[str, ...]:
    ext = os.path.splitext(a.output)[1].lower()
    # an unknown format is the command's own usage error
    return {".pdf": ("reportlab",), ".svg": ("drawsvg",), ".png": ("cv2",)}.get(ext, ())


#: command -> (the optional modules it imports for these arguments, whether
#: it loads the firmware core library, libplim.so)
REQUIREMENTS: Dict[str, Callable[[argparse.Namespace], Tuple[Tuple[str, ...], bool]]] = {
    "tape": lambda a: (_tape_needs(a), False),
    "render": lambda a: (("cv2",) if a.frames else (), False),  # frames: cv2 blur and files
    "verify": lambda a: (("matplotlib", "cv2") if a.images else ("matplotlib",), True),
    "live": lambda a: (("cv2",), True),
    "read": lambda a: (_MODBUS, False),
    "monitor": lambda a: (_MODBUS, False),    # --plot without matplotlib: a warning
    "config": lambda a: (_MODBUS, False),
    "scan": lambda a: (_MODBUS, False),
    "identify": lambda a: (_MODBUS, False),
    "web": lambda a: (("flask",) + _MODBUS, False),
    "snapshot": lambda a: (_MODBUS, False),
}


def requirements(args: argparse.Namespace) -> Tuple[Tuple[str, ...], bool]:
    """(optional modules, needs libplim.so) of a parsed command line."""
    need = REQUIREMENTS.get(args.command)
    return need(args) if need else ((), False)


def check_requirements(args: argparse.Namespace) -> None:
    """Before any work: import the optional packages the command will import
    (MissingPackageError naming the extra that installs them) and open the
    firmware core library if it needs it (native.LibraryError)."""
    modules, lib = requirements(args)
    missing = []
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise MissingPackageError(missing, (EXTRAS[m] for m in missing))
    if lib:
        from . import native

        # --lib FILE is the command's own option (checked there, exit 2)
        given = getattr(args, "lib", None)
        if not (given and not os.path.isfile(given)):
            native.load(given)


# ------------------------------------------------------------ main


def main(argv: Optional[List[str]] = None, out: Optional[TextIO] = None) -> int:
    out = out or sys.stdout
    command = "plim"
    try:
        parser = make_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # argparse: usage message (or --help, --version) printed
            return int(e.code or 0)
        command = f"plim {args.command}"
        try:
            check_requirements(args)
            return args.func(args, out)
        except (sq.SequenceError, ModbusUsageError) as e:
            print(f"{command}: error: {e}", file=sys.stderr)
            return 2
        except (PlimError, ModbusError) as e:
            print(f"{command}: error: {e}", file=sys.stderr)
            return getattr(e, "status", 1)
        except BrokenPipeError:         # standard output closed (plim ... | head)
            return 0
        except OSError as e:            # a file or device no command turned into a message
            where = f"{e.filename}: " if e.filename else ""
            print(f"{command}: error: {where}{e.strerror or e}", file=sys.stderr)
            return 1
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
