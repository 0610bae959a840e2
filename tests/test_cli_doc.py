"""docs/cli.md names every flag of every program and subcommand: a flag added to a parser
without its row (or its mention) in the reference fails here."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from uavswarm.agent.cli import build_parser as agent_parser
from uavswarm.common.session import add_network_arguments
from uavswarm.operator.cli import build_parser as operator_parser
from uavswarm.world.cli import build_parser as world_parser

DOC = Path(__file__).resolve().parents[1] / "docs" / "cli.md"


def _flags(parser: argparse.ArgumentParser, name: str) -> list[tuple[str, str]]:
    """(program or subcommand, long flag) of ``parser`` and of its subcommands."""
    out: list[tuple[str, str]] = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, p in action.choices.items():
                out += _flags(p, f"{name} {sub}")
        elif not isinstance(action, argparse._HelpAction):
            out += [(name, s) for s in action.option_strings if s.startswith("--")]
    return out


def _section(text: str, title: str, *, code: bool = True) -> str:
    """The text of docs/cli.md's section whose heading names the command ``title`` in code
    (``operator fail ID``, ``operator recover ID`` names both; with ``code`` False, whose
    heading starts with ``title``), up to the next heading of its level or higher."""
    named = rf"`(?:[^`]*`, `)?{re.escape(title)}[ `]" if code else re.escape(title)
    m = re.search(rf"^(#+) {named}.*$", text, re.M)
    assert m is not None, f"docs/cli.md has no section for {title}"
    level = len(m.group(1))
    end = re.compile(rf"^#{{1,{level}}} ", re.M).search(text, m.end())
    return text[m.end() : end.start() if end else len(text)]


FLAGS = sorted(
    {
        *_flags(operator_parser(), "operator"),
        *_flags(agent_parser(), "uav-agent"),
        *_flags(world_parser(), "uav-world"),
    }
)


def _network_flags() -> set[str]:
    parser = argparse.ArgumentParser()
    add_network_arguments(parser)
    return {flag for _, flag in _flags(parser, "")}


NETWORK = _network_flags()


def _names(text: str, flag: str) -> bool:
    """``text`` names ``flag`` in code: not a longer flag that starts with it (``--law-param``
    does not name ``--law``)."""
    return re.search(rf"`{re.escape(flag)}(?![\w-])", text) is not None


@pytest.mark.parametrize(("program", "flag"), FLAGS, ids=[f"{p} {f}" for p, f in FLAGS])
def test_cli_md_names_the_flag(program: str, flag: str) -> None:
    text = DOC.read_text()
    where = _section(text, "Network flags", code=False) if flag in NETWORK else _section(text, program)
    assert _names(where, flag), f"docs/cli.md does not name {program} {flag}"


def test_a_longer_flag_does_not_name_a_shorter_one() -> None:
    assert _names("`--law-param NAME=VALUE` and `--law NAME`", "--law")
    assert not _names("`--law-param NAME=VALUE`, `--laws A B`", "--law")
    assert _names("`--scheduler`", "--scheduler") and not _names("`--scheduler-timeout`", "--scheduler")


@pytest.mark.parametrize("command", ["scenario", "up"])
def test_clock_help_says_the_timeline_runs_on_the_worlds_time_when_there_is_one(command: str) -> None:
    """Whatever --clock, a timeline with a world alive runs on its simulated time
    (operator/commands.py ``scenario``; always in ``up``)."""
    sub = next(a for a in operator_parser()._actions if isinstance(a, argparse._SubParsersAction))
    clock = next(a for a in sub.choices[command]._actions if "--clock" in a.option_strings)
    assert clock.help is not None
    assert "simulated time whenever a world is alive" in clock.help
    assert "realtime: the timeline runs on the wall clock" not in clock.help
