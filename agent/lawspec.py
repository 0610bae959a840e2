"""``--law SPEC``: a built-in law by name, a law from outside by ``package.module:Name``,
or one registered under the entry-point group ``uavswarm.laws`` (docs/extending.md).

The same on uav-agent, operator up, operator sim and operator study.  No zenoh here.
"""

from __future__ import annotations

import argparse
import importlib
import math
from collections.abc import Sequence
from typing import Any

from uavswarm.core.lawapi import FormationLaw, law_parameters, with_parameters
from uavswarm.core.laws import LawName, PhaseLaw

ENTRY_POINT_GROUP = "uavswarm.laws"

REQUIRED = ("name", "max_speed", "rate", "fixed_phase", "start_phase")
"""The members of ``FormationLaw``; the three last are called."""


class LawSpecError(ValueError):
    """A --law or --law-param value that names no usable law; the message says what is wrong."""


def _entry_points() -> list[Any]:
    """The laws registered under ``uavswarm.laws`` by the installed packages.

    importlib.metadata is imported here, not with the module: importing it and
    scanning the installed packages cost a process about 0.1 s of CPU, which every
    agent paid at start-up for a help text it never prints."""
    import importlib.metadata

    return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))


def entry_point_names() -> list[str]:
    """The names of the laws registered under ``uavswarm.laws``."""
    return sorted(ep.name for ep in _entry_points())


class _Registered:
    """The registered laws in a help text, looked up when the help is printed."""

    def __str__(self) -> str:
        names = entry_point_names()
        return f", or a registered one ({', '.join(names)})" if names else ""


def add_law_argument(
    p: argparse.ArgumentParser, *flags: str, help_suffix: str, **kwargs: Any
) -> argparse.Action:
    """``p``'s argument ``flags`` that names a law (``load_law``), with a help text that
    says what it accepts, the registered laws included, followed by ``help_suffix``."""
    action = p.add_argument(
        *flags,
        help=f"virtual-phase law: {', '.join(n.value for n in LawName)}%(registered)s, or "
        "package.module:Name (docs/extending.md, docs/formation-laws.md)" + help_suffix,
        **kwargs,
    )
    # argparse expands %(name)s in a help text from the action's attributes, as it prints it.
    action.registered = _Registered()  # type: ignore[attr-defined]
    return action


def load_law(spec: str) -> FormationLaw:
    """The law ``spec`` names, with its default parameters; LawSpecError if there is none."""
    if spec in {n.value for n in LawName}:
        return PhaseLaw.named(spec)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        if not module_name or not attr:
            raise LawSpecError(f"--law {spec!r}: expected package.module:Name")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            raise LawSpecError(f"--law {spec!r}: no module named {exc.name!r}") from None
        except Exception as exc:  # the plugin's own import failed: say so, do not crash
            raise LawSpecError(f"--law {spec!r}: importing {module_name} failed: {exc!r}") from None
        obj: Any = module
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise LawSpecError(f"--law {spec!r}: module {module_name!r} has no attribute {attr!r}")
            obj = getattr(obj, part)
        return _as_law(spec, obj)
    eps = [ep for ep in _entry_points() if ep.name == spec]
    if not eps:
        raise LawSpecError(
            f"--law {spec!r}: no such law (built-in: {', '.join(n.value for n in LawName)}; "
            f"registered under {ENTRY_POINT_GROUP}: {', '.join(entry_point_names()) or 'none'}; "
            "or give package.module:Name)"
        )
    try:
        obj = eps[0].load()
    except Exception as exc:
        raise LawSpecError(f"--law {spec!r}: loading entry point {eps[0].value} failed: {exc!r}") from None
    return _as_law(spec, obj)


def _as_law(spec: str, obj: Any) -> FormationLaw:
    """``obj``, or an instance of it with its defaults if it is a class, checked to be a law."""
    if isinstance(obj, type):
        try:
            obj = obj()
        except Exception as exc:
            raise LawSpecError(
                f"--law {spec!r}: {obj.__name__}() with its defaults failed: {exc!r}"
            ) from None
    missing = [m for m in REQUIRED if not hasattr(obj, m)]
    not_callable = [m for m in REQUIRED[2:] if hasattr(obj, m) and not callable(getattr(obj, m))]
    if missing or not_callable or not isinstance(obj, FormationLaw):
        what = f"lacks {', '.join(missing)}" if missing else f"{', '.join(not_callable)} not callable"
        raise LawSpecError(
            f"--law {spec!r}: {type(obj).__name__} is not a formation law ({what}; "
            "the interface is uavswarm.core.laws.FormationLaw, docs/extending.md)"
        )
    if not isinstance(obj.name, str) or not obj.name:
        raise LawSpecError(f"--law {spec!r}: its name must be a non-empty string, got {obj.name!r}")
    return obj


def parse_parameters(law: FormationLaw, items: Sequence[str]) -> FormationLaw:
    """``law`` with ``NAME=VALUE`` items applied, each value read as the type of the
    parameter's default (float, int, bool; ``none`` for an optional one)."""
    params = law_parameters(law)
    values: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise LawSpecError(f"--law-param {item!r}: expected NAME=VALUE")
        if key not in params:
            known = ", ".join(params) or "none"
            raise LawSpecError(f"--law-param {item!r}: law {law.name} has no parameter {key!r} ({known})")
        values[key] = _value(item, params[key], text.strip())
    try:
        return with_parameters(law, values)
    except (TypeError, ValueError) as exc:
        raise LawSpecError(f"--law-param: {exc}") from None


def _value(item: str, default: object, text: str) -> object:
    if text.lower() == "none":
        return None
    try:
        if isinstance(default, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text.lower() in ("true", "1")
        if isinstance(default, int):
            return int(text)
        value = float(text)
    except ValueError:
        kind = type(default).__name__ if default is not None else "float"
        raise LawSpecError(f"--law-param {item!r}: not a {kind}: {text!r}") from None
    if not math.isfinite(value):
        raise LawSpecError(f"--law-param {item!r}: not a finite number: {text!r}")
    return value
