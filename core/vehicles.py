"""Vehicle profiles: the ``VehicleParams`` of a named vehicle or of a TOML file.

``--vehicle`` takes a shipped profile's name (core/profiles/<name>.toml: ``mambo``,
``crazyflie``) or the path of a TOML file of the same form: the fields of
``VehicleParams`` as numbers, an optional ``name`` and ``description``, and an
optional ``[sources]`` table saying where each value comes from.  A file with an
unknown key, a missing field, a value of the wrong type or a vehicle that cannot
be (thrust below its weight, a non-positive inertia) is refused with a
``ProfileError`` that names the file and the field.  Pure code: no zenoh.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path

from uavswarm.core.constants import VehicleParams

PROFILE_DIR = Path(__file__).parent / "profiles"
"""The shipped profiles, package data of uavswarm.core (pyproject.toml)."""
PROFILES: tuple[str, ...] = ("mambo", "crazyflie")
"""The profiles shipped in core/profiles/."""

NUMBERS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(VehicleParams) if f.name != "name")
"""The physical fields of a profile, each a number in its file."""
_TEXTS = ("name", "description")
_FLEET_ITEM = re.compile(r"^(\d+)=(.+)$")


class ProfileError(ValueError):
    """A refused vehicle profile: the message names the file and the field."""


def load_profile(spec: str) -> VehicleParams:
    """The profile ``spec``: a shipped profile's name, or the path of a TOML file."""
    if spec in PROFILES:
        text = (PROFILE_DIR / f"{spec}.toml").read_text("utf-8")
        return parse_profile(text, origin=spec, default_name=spec)
    path = Path(spec)
    if path.suffix != ".toml":
        raise ProfileError(
            f"vehicle {spec!r}: neither a shipped profile ({', '.join(PROFILES)}) nor a .toml file"
        )
    try:
        text = path.read_text("utf-8")
    except OSError as exc:
        raise ProfileError(f"vehicle profile {spec}: cannot read it ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ProfileError(f"vehicle profile {spec}: not UTF-8 text") from None
    return parse_profile(text, origin=spec, default_name=path.stem)


def parse_profile(text: str, *, origin: str, default_name: str) -> VehicleParams:
    """The ``VehicleParams`` of the TOML ``text`` (read from ``origin``, for the messages)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"vehicle profile {origin}: not TOML ({exc})") from None
    unknown = sorted(set(data) - {*NUMBERS, *_TEXTS, "sources"})
    if unknown:
        raise ProfileError(
            f"vehicle profile {origin}: unknown key {unknown[0]!r} (known: {', '.join((*_TEXTS, *NUMBERS))}, "
            "[sources])"
        )
    for key in _TEXTS:
        if key in data and not isinstance(data[key], str):
            raise ProfileError(f"vehicle profile {origin}: {key} must be a string, got {data[key]!r}")
    _check_sources(data.get("sources", {}), origin)
    values: dict[str, float] = {}
    for key in NUMBERS:
        if key not in data:
            raise ProfileError(f"vehicle profile {origin}: {key} is missing")
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ProfileError(f"vehicle profile {origin}: {key} must be a number, got {v!r}")
        if not math.isfinite(v):
            raise ProfileError(f"vehicle profile {origin}: {key} must be finite, got {v}")
        values[key] = float(v)
    try:
        return VehicleParams(name=data.get("name", default_name), **values)
    except ValueError as exc:
        raise ProfileError(f"vehicle profile {origin}: {exc}") from None


def profile_sources(name: str) -> dict[str, str]:
    """The ``[sources]`` table of shipped profile ``name``: field -> where its value comes from."""
    if name not in PROFILES:
        raise ProfileError(f"no shipped profile {name!r} (shipped: {', '.join(PROFILES)})")
    text = (PROFILE_DIR / f"{name}.toml").read_text("utf-8")
    sources: dict[str, str] = tomllib.loads(text).get("sources", {})
    return sources


def _check_sources(sources: object, origin: str) -> None:
    if not isinstance(sources, dict):
        raise ProfileError(f"vehicle profile {origin}: sources must be a table, got {sources!r}")
    for key, value in sources.items():
        if key not in NUMBERS:
            raise ProfileError(f"vehicle profile {origin}: sources.{key} names no field of a profile")
        if not isinstance(value, str):
            raise ProfileError(f"vehicle profile {origin}: sources.{key} must be a string, got {value!r}")


def fleet_specs(specs: Sequence[str], agents: int, flag: str = "--vehicle") -> tuple[str, ...]:
    """The profile (a name or a path) of each of ``agents`` vehicles (index id - 1) from
    ``--vehicle`` values: ``PROFILE`` sets every vehicle's (the last such wins; default
    ``mambo``) and ``ID=PROFILE`` one vehicle's, whatever their order: ``crazyflie 3=mambo``.
    ``flag`` is the option the errors name.
    """
    default = "mambo"
    by_id: dict[int, str] = {}
    for spec in specs:
        item = _FLEET_ITEM.match(spec)
        if item is None:
            default = spec
            continue
        vid = int(item.group(1))
        if not 1 <= vid <= agents:
            raise ProfileError(f"{flag} {spec}: no vehicle {vid} in a fleet of {agents}")
        if vid in by_id:
            raise ProfileError(f"{flag} {spec}: vehicle {vid} was given a profile already")
        by_id[vid] = item.group(2)
    return tuple(by_id.get(vid, default) for vid in range(1, agents + 1))


def fleet_profiles(specs: Sequence[str], agents: int) -> tuple[VehicleParams, ...]:
    """The ``VehicleParams`` of each vehicle of ``fleet_specs(specs, agents)``, each file read once."""
    per_vehicle = fleet_specs(specs, agents)
    loaded = {spec: load_profile(spec) for spec in set(per_vehicle)}
    return tuple(loaded[spec] for spec in per_vehicle)


def fleet_summary(profiles: Sequence[VehicleParams]) -> str:
    """Which vehicle ids fly which profile, e.g. "1-3, 5 crazyflie (0.027 kg); 4 mambo (0.063 kg)"."""
    ids: dict[VehicleParams, list[int]] = {}
    for vid, v in enumerate(profiles, start=1):
        ids.setdefault(v, []).append(vid)
    parts = []
    for v, vids in ids.items():
        runs: list[str] = []
        start = prev = vids[0]
        for vid in [*vids[1:], 0]:
            if vid != prev + 1:
                runs.append(str(start) if start == prev else f"{start}-{prev}")
                start = vid
            prev = vid
        parts.append(f"{', '.join(runs)} {v.name} ({v.mass} kg)")
    return "; ".join(parts)


MAMBO: VehicleParams = load_profile("mambo")
"""The Parrot Mambo, the paper's vehicle and every command's default."""
CRAZYFLIE: VehicleParams = load_profile("crazyflie")
"""The Bitcraze Crazyflie 2.1."""
