"""``plim tape``: print a position tape at exact scale (docs/conventions.md section 7).

``register(subparsers)`` adds the subcommand; ``cmd_tape(args, out)`` checks
the whole request (plim.tape.plan) before anything is written, then writes
the output and its manifest FILE.json together (plim.tape.write). Bad
requests raise plim.tape.TapeError (or plim.sequence.SequenceError for a
family or ID outside the tables): one line on standard error, exit status 2.
"""

from __future__ import annotations

import argparse
import os
from typing import TextIO

from . import sequence as sq
from . import tape as tp
from .argtypes import add_pitch_options, float_arg as _float, int_arg as _int


DESCRIPTION = """\
Print the tape from bit START at exact scale (1 bit = PITCH mm on paper at
100 % print scale) as a vector PDF or SVG, or a PNG at --dpi, and write its
manifest beside it as FILE.json (family, ID, polynomial, pitch, start bit,
bit count, segments): the sensor is configured from the manifest.
Without --page the output is one strip on a page sized to it; with --page
the tape is split into segments stacked on A4 or Letter sheets (landscape)
or on a roll WIDTH mm wide and LENGTH mm long. Each segment prints
--overlap-mm past its end: cut the next segment at its start mark and lay it
on the join mark. Every page has a 100 mm scale bar to check the print scale.
SVG and PNG outputs of several pages are FILE-1.svg, FILE-2.svg, ...
The manifest lists the files it describes. The same tape written again in
another format (-o FILE.png after -o FILE.pdf) is added to it; a FILE.json
that describes another tape is never replaced silently: the command stops
(exit status 1) naming the fields that differ, unless --force.
--repair FROM_MM TO_MM prints a patch of the exact bits over
[FROM - overlap, TO + overlap] for a damaged stretch.
"""


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "tape", help="print a position tape (PDF, SVG or PNG) and its manifest",
        description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--degree", "-M", type=_int, default=sq.DEFAULT_DEGREE,
                   help=f"sequence family: degree M, {sq.MIN_DEGREE}..{sq.MAX_DEGREE} "
                        f"(default {sq.DEFAULT_DEGREE})")
    p.add_argument("--id", type=_int, default=sq.DEFAULT_ID,
                   help=f"polynomial ID (default {sq.DEFAULT_ID})")
    add_pitch_options(p, 1.0)
    p.add_argument("--start", type=_int, default=None, metavar="S",
                   help="first bit index (default 0)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--bits", type=_int, metavar="N",
                   help="number of bits (default: to the end of the sequence)")
    g.add_argument("--length-mm", type=_float, metavar="L",
                   help="tape length in mm, rounded up to whole bits")
    p.add_argument("-o", "--output", required=True, metavar="FILE.svg|FILE.pdf|FILE.png",
                   help="output file; the format is taken from the extension")
    p.add_argument("--height-mm", type=_float, default=10.0,
                   help="height of the bar band the sensor reads (default 10)")
    p.add_argument("--label-every-mm", type=_float, default=10.0,
                   help="absolute position labels every N mm, below the bars; 0 for none "
                        "(default 10)")
    p.add_argument("--tick-every-mm", type=_float, default=1.0,
                   help="tick marks every N mm, below the bars; 0 for none (default 1)")
    p.add_argument("--quiet-mm", type=_float, default=5.0,
                   help="white quiet zone before the first and after the last bit (default 5)")
    p.add_argument("--page", default=None, metavar="A4|Letter|roll:WIDTHxLENGTH",
                   help="split onto pages: A4 or Letter (landscape) or a roll WIDTH x LENGTH "
                        "mm (default: one strip, page sized to it)")
    p.add_argument("--margin-mm", type=_float, default=None,
                   help="page margin (default 10 on sheets, 3 on a roll, 5 without --page)")
    p.add_argument("--dpi", type=_float, default=600.0,
                   help="PNG resolution in dots per inch (default 600)")
    p.add_argument("--repair", type=_float, nargs=2, metavar=("FROM_MM", "TO_MM"),
                   help="print a patch for the damaged stretch FROM..TO (tape coordinates)")
    p.add_argument("--overlap-mm", type=_float, default=5.0,
                   help="overlap of a repair patch on the tape at each end, and of each "
                        "segment on the next (default 5)")
    p.add_argument("--min-feature-mm", type=_float, default=0.2,
                   help="the smallest feature the printer places: a finer pitch is refused "
                        "(default 0.2)")
    p.add_argument("--force", action="store_true",
                   help="replace FILE.json even if it describes another tape")
    p.set_defaults(func=cmd_tape)
    return p


def cmd_tape(args, out: TextIO) -> int:
    fmt = tp.output_format(args.output)
    layout = tp.plan(
        degree=args.degree, ident=args.id, pitch_mm=args.pitch_mm, start=args.start,
        bits=args.bits, length_mm=args.length_mm, height_mm=args.height_mm,
        label_every_mm=args.label_every_mm, tick_every_mm=args.tick_every_mm,
        quiet_mm=args.quiet_mm, page=args.page, overlap_mm=args.overlap_mm,
        repair=tuple(args.repair) if args.repair else None,
        min_feature_mm=args.min_feature_mm, margin_mm=args.margin_mm,
        fmt=fmt, dpi=args.dpi)
    d = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(d):
        raise tp.TapeError(f"cannot write {args.output}: no directory {d}")
    files = tp.write(layout, args.output, fmt=fmt, dpi=args.dpi, force=args.force)
    p = layout.pitch
    what = "repair patch" if layout.kind == "repair" else "tape"
    out.write(f"{what}: family {layout.degree} ID {layout.ident} (0x{layout.poly:X}), "
              f"pitch {tp._fmt(p)} mm, bits {layout.start_bit}-{layout.end_bit - 1} "
              f"({tp._fmt(layout.start_bit * p)}-{tp._fmt(layout.end_bit * p)} mm), "
              f"{len(layout.segments)} segment(s) on {len(layout.pages)} page(s) "
              f"{layout.page_spec.name}\n")
    for f in files:
        out.write(f"wrote {f}\n")
    return 0
