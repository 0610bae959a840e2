"""Commands started as a terminal's shell starts them, whatever the tests' own process has.

The tests may run as a shell's background job (tests/lanes.sh runs the unit tests so),
which hands SIGINT on ignored, or under nohup, which hands SIGHUP on ignored.  A process
started with a signal ignored keeps it so (Python does, and ``interrupt_on_signals`` leaves
it, as a background job asks): the Ctrl-C or the closed terminal that a test sends it would
be nothing, and the test would see the command run to its end."""

from __future__ import annotations

import sys
from collections.abc import Sequence

_EXEC = (
    "import os, signal, sys; signal.signal(signal.SIGINT, signal.{sigint}); "
    "signal.signal(signal.SIGHUP, signal.{sighup}); os.execv(sys.argv[1], sys.argv[1:])"
)


def from_a_terminal(argv: Sequence[str], sigint: str = "SIG_DFL", sighup: str = "SIG_DFL") -> list[str]:
    """The command line that runs ``argv`` (its first item a path) in the process it starts
    (exec: the same pid), with SIGINT and SIGHUP at their defaults, or at ``SIG_IGN`` as a
    background job (``sigint``) or nohup (``sighup``) hands them on."""
    return [sys.executable, "-c", _EXEC.format(sigint=sigint, sighup=sighup), *argv]


def operator_cli(*args: str) -> list[str]:
    """``operator ARGS`` from a terminal, through this interpreter."""
    return from_a_terminal([sys.executable, "-m", "uavswarm.operator.cli", *args])
