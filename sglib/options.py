"""Types of the ``sglib`` command-line options: every count is checked where argparse parses
it, so ``--batch-size -5`` or ``--batch-size 0`` is one usage line naming the option instead
of a traceback from the DataLoader or a silent fall-back to the profile's default."""

from __future__ import annotations

import argparse


def _integer(text: str, least: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"{what}, got {value}")
    return value


def count(text: str) -> int:
    """A positive integer (batch sizes, workers, devices, epochs, timeouts)."""
    return _integer(text, 1, "must be a positive integer")


def index(text: str) -> int:
    """A non-negative integer (seeds, positions)."""
    return _integer(text, 0, "must be a non-negative integer")
