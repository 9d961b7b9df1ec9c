"""argparse value types shared by the ``plim`` subcommands."""

import argparse


def int_arg(text: str) -> int:
    """An integer in decimal or 0x hexadecimal."""
    try:
        return int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def float_arg(text: str) -> float:
    """A number."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


class _PitchAction(argparse.Action):
    """--pitch-mm MM or --pitch-um UM: either sets both args.pitch_mm and
    args.pitch_um, and args.pitch_option to the form given (for messages)."""

    def __call__(self, parser, namespace, values, option_string=None):
        v = float(values)
        mm, um = (v, v * 1000.0) if self.dest == "pitch_mm" else (v / 1000.0, v)
        namespace.pitch_mm, namespace.pitch_um = mm, um
        namespace.pitch_option = f"{option_string} {v:g}"


def add_pitch_options(p: argparse.ArgumentParser, default_mm: float = 1.0,
                      what: str = "bit pitch") -> None:
    """The bit pitch as --pitch-mm MM or --pitch-um UM (one of them): both
    set args.pitch_mm (mm) and args.pitch_um (um)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--pitch-mm", type=float_arg, action=_PitchAction, metavar="MM",
                   help=f"{what} in mm (default {default_mm:g}); or --pitch-um")
    g.add_argument("--pitch-um", type=float_arg, action=_PitchAction, metavar="UM",
                   help=f"{what} in um (default {default_mm * 1000:g}); or --pitch-mm")
    p.set_defaults(pitch_mm=default_mm, pitch_um=default_mm * 1000.0,
                   pitch_option=f"--pitch-mm {default_mm:g} (the default)")


def whole_um(pitch_um: float) -> bool:
    """True when a pitch in um is a whole number of um (the detector's and
    the sensor's pitch are whole um)."""
    return abs(pitch_um - round(pitch_um)) <= 1e-6 * max(1.0, abs(pitch_um))
