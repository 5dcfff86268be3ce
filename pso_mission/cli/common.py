"""Argument parsing helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import math

from ..errors import InputError

__all__ = ["parse_xyz", "positive_float", "non_negative_float"]


def parse_xyz(text: str, what: str = "point") -> tuple[float, float, float]:
    """``"X,Y,Z"`` metres to a tuple; a clear InputError otherwise."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"{what} {text!r} is not X,Y,Z: give three numbers in metres, e.g. 1000,1000,800")
    return values  # type: ignore[return-value]


def _number_type(check, description: str):
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or not check(value):
            raise argparse.ArgumentTypeError(f"{text!r} must be {description}")
        return value

    return convert


positive_float = _number_type(lambda v: v > 0, "a positive number")
non_negative_float = _number_type(lambda v: v >= 0, "zero or a positive number")
