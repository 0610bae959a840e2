"""Command-line flags of the agent's control law that the in-process simulator
(``operator sim``) takes too, so that both read them alike.  No zenoh here."""

from __future__ import annotations

import argparse
import math

from uavswarm.agent.lawspec import LawSpecError, add_law_argument, load_law, parse_parameters
from uavswarm.core.constants import VehicleParams
from uavswarm.core.control_kernels import REFERENCE_LEAD
from uavswarm.core.lawapi import FormationLaw, law_parameters, with_parameters
from uavswarm.core.laws import DEFAULT_GAINS, DEFAULT_LAW, MAX_HOPS, PhaseLaw
from uavswarm.core.position_control import ObserverParams
from uavswarm.core.vehicles import PROFILES, ProfileError, load_profile


def add_law_flags(p: argparse.ArgumentParser) -> None:
    """--law, --gain and --law-param, the same on uav-agent and operator sim."""
    add_law_argument(
        p, "--law", default=DEFAULT_LAW.value, metavar="LAW", help_suffix=" (default: %(default)s)"
    )
    p.add_argument(
        "--gain",
        type=float,
        default=None,
        help="law gain k [1/s], for a law with a gain parameter (default per law: "
        + ", ".join(f"{k.value} {v}" for k, v in DEFAULT_GAINS.items())
        + ")",
    )
    p.add_argument(
        "--law-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set one of the law's parameters (repeatable; docs/extending.md)",
    )


def law_from_args(args: argparse.Namespace) -> FormationLaw:
    """The law of --law with --gain, --law-param, --predict-phases and --ring-hops (and
    --reference-speed where the command has it) applied; LawSpecError on a bad value."""
    law = load_law(args.law)
    if isinstance(law, PhaseLaw) and args.gain is not None:
        law = PhaseLaw.named(law.name, args.gain)
    elif args.gain is not None:
        law = _set(law, "gain", args.gain, "--gain")
    reference_speed = getattr(args, "reference_speed", None)
    if reference_speed is not None:
        law = _set(law, "max_speed", reference_speed or None, "--reference-speed")
    law = law_with_flags(law, args)
    return parse_parameters(law, args.law_param)


def _set(law: FormationLaw, key: str, value: object, flag: str) -> FormationLaw:
    try:
        return with_parameters(law, {key: value})
    except (TypeError, ValueError) as exc:
        raise LawSpecError(f"{flag}: {exc}") from None


def add_phase_reading_flags(p: argparse.ArgumentParser) -> None:
    """--predict-phases, --ring-hops, --gust-observer and --reference-lead, the same on uav-agent
    and operator sim."""
    p.add_argument(
        "--predict-phases",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="read each heard phase extrapolated to the present (phase + phase_rate * age), which "
        "tolerates radio latency; default: the law's (on for ring-unrolled, off for the others)",
    )
    p.add_argument(
        "--ring-hops",
        type=int,
        default=None,
        metavar="H",
        help="node pairs the ring laws use on each side: 1 the nearest ahead and behind only, H > 1 "
        "the m-th nearest too for m <= H where heard on both sides; default: the law's "
        "(4 for ring-unrolled, 1 for ring)",
    )
    p.add_argument(
        "--gust-observer",
        type=float,
        default=ObserverParams().time_constant,
        metavar="TAU",
        help="time constant of the acceleration-disturbance observer whose estimate the "
        "position loop feeds forward [s] (0: off, eq. (9) alone; default: %(default)s)",
    )
    p.add_argument(
        "--reference-lead",
        type=float,
        default=REFERENCE_LEAD,
        metavar="M",
        help="the reference waits for its robot once more than this far ahead of it along the "
        "shape [m] (0: never; default: %(default)s)",
    )


def reference_lead_of(args: argparse.Namespace) -> float | None:
    """--reference-lead as ``AgentConfig.reference_lead`` (0: None); ValueError when negative or
    not finite."""
    lead = float(args.reference_lead)
    if not (math.isfinite(lead) and lead >= 0.0):
        raise ValueError(f"--reference-lead must be 0 or a positive distance, got {args.reference_lead}")
    return lead or None


def law_with_flags(law: FormationLaw, args: argparse.Namespace) -> FormationLaw:
    """``law`` with --predict-phases and --ring-hops applied; ValueError on a bad value."""
    if args.predict_phases is not None:
        law = _set(law, "predicts", args.predict_phases, "--predict-phases")
    if args.ring_hops is not None:
        if not 1 <= args.ring_hops <= MAX_HOPS:
            raise ValueError(f"--ring-hops must be in [1, {MAX_HOPS}], got {args.ring_hops}")
        if isinstance(law, PhaseLaw) and "hops" not in law_parameters(law):  # the Kuramoto laws
            raise ValueError(
                f"--ring-hops has no effect on --law {law.name.value}: only the ring laws pair nodes"
            )
        law = _set(law, "hops", args.ring_hops, "--ring-hops")
    return law


def vehicle_profile(text: str) -> VehicleParams:
    """``--vehicle``'s type: a shipped profile's name or a TOML file (core/vehicles.py)."""
    try:
        return load_profile(text)
    except ProfileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_vehicle_flag(p: argparse.ArgumentParser, *, flies: str) -> None:
    """--vehicle, the same on uav-agent and operator sim: the profile ``flies`` (what uses it)."""
    p.add_argument(
        "--vehicle",
        type=vehicle_profile,
        default="mambo",
        metavar="|".join(PROFILES) + "|PATH.toml",
        help=f"the vehicle profile {flies} (docs/vehicles.md; default: %(default)s)",
    )
