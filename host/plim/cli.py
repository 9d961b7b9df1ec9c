"""The ``plim`` command line (docs/conventions.md section 7).

Each subcommand is a function ``cmd_NAME(args, out) -> int``; ``main(argv)``
parses, dispatches and turns a SequenceError (a request outside what a family
allows) or another bad argument into one line on standard error and exit
status 2, and a ModbusError (a request to a sensor that failed) into one line
and exit status 1.
"""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional, TextIO

from . import sequence as sq
from . import cmd_live, cmd_modbus, cmd_render, cmd_tape, cmd_verify
from .cmd_live import LiveError
from .modbus import ModbusError, ModbusUsageError
from .cmd_render import RenderError
from .cmd_verify import VerifyError
from .tape import TapeError
from .argtypes import float_arg as _float, int_arg as _int


class UsageError(ValueError):
    """A bad option value: reported on one line, exit status 2."""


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
        raise UsageError(f"--pitch-mm must be greater than 0 (got {args.pitch_mm})")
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
    p.add_argument("--pitch-mm", type=_float, default=1.0, help="bit pitch in mm (default 1.0)")
    p.add_argument("--window", type=_int, default=32,
                   help="bits checked, len_check of the report (default 32)")
    p.set_defaults(func=cmd_families)

    cmd_tape.register(sub)
    cmd_render.register(sub)
    cmd_verify.register(sub)
    cmd_live.register(sub)
    cmd_modbus.register(sub)
    return ap


def main(argv: Optional[List[str]] = None, out: Optional[TextIO] = None) -> int:
    out = out or sys.stdout
    parser = make_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse: usage message already printed
        return int(e.code or 0)
    try:
        return args.func(args, out)
    except (sq.SequenceError, UsageError, TapeError, RenderError, VerifyError, LiveError,
            ModbusUsageError) as e:
        print(f"plim {args.command}: error: {e}", file=sys.stderr)
        return 2
    except ModbusError as e:
        print(f"plim {args.command}: error: {e}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
