"""Argument types and checks of the operator's formation flags, shared by the parser
(operator/cli.py) and the subcommands (operator/commands.py)."""

from __future__ import annotations

import argparse
import math

from uavswarm.core.constants import MAX_POSITION, MAX_RADIUS
from uavswarm.core.formation import Shape, farthest_coordinate

MIN_ALTITUDE = 0.2
MAX_ALTITUDE = 10.0
MAX_TARGET = MAX_POSITION


class ArgumentError(ValueError):
    pass


def finite(name: str):  # type: ignore[no-untyped-def]
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return v

    return parse


def positive_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"ID must be a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"ID must be a positive integer (>= 1), got {value}")
    return value


def add_formation_args(p: argparse.ArgumentParser, *, prefix: str = "", altitude: float | None = 0.8) -> None:
    p.add_argument(
        f"--{prefix}radius",
        type=finite("--radius"),
        default=0.8,
        help=f"formation radius R [m], in (0, {MAX_RADIUS}] (default: %(default)s)",
    )
    p.add_argument(
        f"--{prefix}target",
        type=finite("--target"),
        nargs=2,
        metavar=("X", "Y"),
        default=[0.0, 0.0],
        help="formation centre p_T [m] (default: 0 0)",
    )
    p.add_argument(
        f"--{prefix}altitude",
        type=finite("--altitude"),
        default=altitude,
        help="hover altitude [m], within --safe-altitude "
        + ("(default: %(default)s)" if altitude is not None else "(default: the paper's for the scenario)"),
    )
    p.add_argument(
        f"--{prefix}safe-altitude",
        type=finite("--safe-altitude"),
        nargs=2,
        metavar=("LO", "HI"),
        default=[MIN_ALTITUDE, MAX_ALTITUDE],
        help=f"the altitudes this operator may command [m] (default: {MIN_ALTITUDE} {MAX_ALTITUDE})",
    )


def check_formation_args(
    radius: float,
    target: list[float],
    altitude: float | None,
    alpha: float | None,
    shape: Shape,
    safe_altitude: tuple[float, float] = (MIN_ALTITUDE, MAX_ALTITUDE),
) -> None:
    lo, hi = safe_altitude
    if not (MIN_ALTITUDE <= lo < hi <= MAX_ALTITUDE):
        raise ArgumentError(
            f"--safe-altitude must be LO < HI within [{MIN_ALTITUDE}, {MAX_ALTITUDE}] m, got {lo} {hi}"
        )
    if not 0.0 < radius <= MAX_RADIUS:
        raise ArgumentError(f"--radius must be in (0, {MAX_RADIUS}] m, got {radius}")
    if altitude is not None and not lo <= altitude <= hi:
        raise ArgumentError(f"--altitude must be in [{lo}, {hi}] m (the safe range), got {altitude}")
    if any(abs(c) > MAX_TARGET for c in target):
        raise ArgumentError(f"--target coordinates must be within +-{MAX_TARGET} m, got {target}")
    if (far := farthest_coordinate(shape, radius, target)) > MAX_TARGET:
        raise ArgumentError(
            f"--target and --radius: the {shape.value}'s references would reach {far:g} m along an axis,"
            f" beyond +-{MAX_TARGET:g} m"
        )
    if alpha is not None and shape is Shape.SECTOR and not 0.0 < alpha <= 2 * math.pi:
        raise ArgumentError(f"--alpha (alpha_S of a sector) must be in (0, 2 pi] rad, got {alpha}")
    if alpha is not None and abs(alpha) > 4 * math.pi:
        raise ArgumentError(f"--alpha must be within +-4 pi rad, got {alpha}")
