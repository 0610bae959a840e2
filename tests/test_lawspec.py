"""A law named on the command line (agent/lawspec.py): the interface it must implement
(core/lawapi.py FormationLaw), loading it by --law from a built-in name, a module path
or a registered entry point (the example package's splay law, which the Makefile
installs), its parameters, and the commands' refusals."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest
from uavswarm_splay import SplayLaw

from uavswarm.agent import cli as agent_cli
from uavswarm.agent.lawspec import LawSpecError, load_law, parse_parameters
from uavswarm.core.lawapi import FormationLaw, Heard, law_parameters, with_parameters
from uavswarm.core.laws import LawName, PhaseLaw
from uavswarm.operator import cli as operator_cli


class NotALaw:
    name = "half"

    def rate(self, own_id: int, own_phase: float, heard: Sequence[Heard], fixed_phase: float | None) -> float:
        return 0.0


def test_the_laws_implement_the_interface() -> None:
    for name in LawName:
        assert isinstance(PhaseLaw.named(name), FormationLaw)
    assert isinstance(SplayLaw(), FormationLaw)
    assert not isinstance(NotALaw(), FormationLaw)
    assert law_parameters(SplayLaw()) == {
        "gain": 1.0,
        "omega": 0.0,
        "agents": 0,
        "predicts": True,
        "max_speed": None,
    }


def test_a_law_s_parameters_are_the_fields_it_reads() -> None:
    """The Kuramoto laws never read ``hops`` (``PhaseLaw.unread_parameters``); a plugin's
    fields are all its parameters."""
    assert list(law_parameters(PhaseLaw.named("paper"))) == ["gain", "max_speed", "predicts"]
    assert list(law_parameters(PhaseLaw.named("ring"))) == ["gain", "max_speed", "predicts", "hops"]
    with pytest.raises(ValueError, match="law paper-self has no parameter 'hops'"):
        with_parameters(PhaseLaw.named("paper-self"), {"hops": 2})
    assert parse_parameters(SplayLaw(), ["omega=0.5"]) == SplayLaw(omega=0.5)


def test_load_law_by_name_module_path_and_entry_point() -> None:
    assert load_law("ring") == PhaseLaw.named("ring")
    assert load_law("uavswarm_splay.law:SplayLaw") == SplayLaw()
    assert load_law("splay") == SplayLaw()  # the example package's entry point


def test_an_agent_starts_without_scanning_for_registered_laws() -> None:
    """Importing importlib.metadata and scanning the installed packages cost an agent
    about 0.1 s of CPU at start-up: the registered laws are looked up only for a law
    that is neither built in nor a module path, and for the help text as it prints."""
    code = (
        "import sys; from uavswarm.agent import cli; "
        "args = cli.build_parser().parse_args(['--id', '1', '--law', 'ring']); "
        "from uavswarm.agent.flags import law_from_args; law_from_args(args); "
        "print('importlib.metadata' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert (r.returncode, r.stdout.strip()) == (0, "False"), r.stderr
    help_text = " ".join(agent_cli.build_parser().format_help().split()).replace(
        "ring- unrolled", "ring-unrolled"
    )
    assert "ring-unrolled, or a registered one (splay), or package.module:Name" in help_text


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("no_such_pkg.laws:Law", "no module named 'no_such_pkg'"),
        ("uavswarm_splay.law:Nope", "module 'uavswarm_splay.law' has no attribute 'Nope'"),
        (
            "json:dumps",
            "function is not a formation law .lacks name, max_speed, rate, fixed_phase, start_phase",
        ),
        (f"{__name__}:NotALaw", "NotALaw is not a formation law .lacks max_speed, fixed_phase, start_phase"),
        ("kuramoto", "no such law .built-in: paper, paper-self, ring, ring-unrolled; registered .*splay"),
        (":Law", "expected package.module:Name"),
    ],
)
def test_a_bad_law_is_refused_with_what_is_wrong(spec: str, message: str) -> None:
    with pytest.raises(LawSpecError, match=message):
        load_law(spec)


def test_law_parameters_are_set_by_name_and_type() -> None:
    law = parse_parameters(SplayLaw(), ["agents=4", "gain=2.5", "predicts=false", "max-speed=0.4"])
    assert law == SplayLaw(agents=4, gain=2.5, predicts=False, max_speed=0.4)
    with pytest.raises(LawSpecError, match="law splay has no parameter 'hops'"):
        parse_parameters(SplayLaw(), ["hops=2"])
    with pytest.raises(LawSpecError, match="not a int: 'four'"):
        parse_parameters(SplayLaw(), ["agents=four"])
    with pytest.raises(LawSpecError, match="gain must be positive"):
        parse_parameters(SplayLaw(), ["gain=-1"])
    for not_finite in ("nan", "inf", "-inf"):  # a plugin law's own checks need not see them
        with pytest.raises(
            LawSpecError, match=f"'max-speed={not_finite}': not a finite number: '{not_finite}'"
        ):
            parse_parameters(SplayLaw(), [f"max-speed={not_finite}"])


@pytest.mark.parametrize(
    "argv",
    [
        ["uav-agent", "--id", "1", "--law", "no_such_pkg:Law"],
        ["uav-agent", "--id", "1", "--law", "splay", "--ring-hops", "2"],
        ["operator", "sim", "--agents", "3", "--law", "json:dumps"],
        ["operator", "sim", "--agents", "3", "--law", "splay", "--law-param", "nope=1"],
        ["operator", "study", "--law", "uavswarm_splay.law:Nope", "--n", "3"],
        ["operator", "study", "--law", "splay", "ring", "--law-param", "omega=0.5", "--n", "3"],
    ],
)
def test_the_commands_exit_2_on_a_bad_law(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    main = agent_cli.main if argv[0] == "uav-agent" else operator_cli.main
    with pytest.raises(SystemExit) as exc:
        main(argv[1:])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--law" in err or "--ring-hops" in err, err


def test_operator_up_refuses_a_bad_law_before_starting_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["up", "--agents", "2", "--law", "uavswarm_splay.law:Nope", "--out", str(out)]
    with pytest.raises(SystemExit) as exc:
        operator_cli.main(argv)
    assert exc.value.code == 2
    assert "has no attribute 'Nope'" in capsys.readouterr().err
    assert not out.exists()  # no process was started: none wrote its log there
