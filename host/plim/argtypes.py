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
