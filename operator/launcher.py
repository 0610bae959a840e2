"""``operator up``: one world and N agent processes on this machine.

The local equivalent of the compose deployment: every process is a separate OS
process that talks to the others only over zenoh.  Children run in their own
session, so that a Ctrl-C reaches the operator only, which then lands the
agents first and stops the world last.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from uavswarm.common.session import NetworkOptions, as_argv

LOG = logging.getLogger("operator")


@dataclass
class Child:
    name: str
    process: subprocess.Popen[bytes]
    log_path: Path
    log_file: IO[bytes]

    @property
    def pid(self) -> int:
        return self.process.pid


@dataclass
class LocalSwarm:
    """Start, watch and stop a world and its agents. Use as a context manager."""

    agents: int
    net: NetworkOptions
    out_dir: Path
    world_args: list[str] = field(default_factory=list)
    agent_args: list[str] = field(default_factory=list)
    children: list[Child] = field(default_factory=list)

    def __enter__(self) -> LocalSwarm:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        net = as_argv(self.net)
        self._spawn(
            "world", ["-m", "uavswarm.world.cli", "--agents", str(self.agents), *net, *self.world_args]
        )
        for i in range(1, self.agents + 1):
            self._spawn(f"agent-{i}", ["-m", "uavswarm.agent.cli", "--id", str(i), *net, *self.agent_args])
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _spawn(self, name: str, args: list[str]) -> None:
        log_path = self.out_dir / f"{name}.log"
        log_file = log_path.open("wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            [sys.executable, *args],
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env=env,
        )
        self.children.append(Child(name=name, process=proc, log_path=log_path, log_file=log_file))
        LOG.debug("started %s (pid %d)", name, proc.pid)

    @property
    def agent_children(self) -> list[Child]:
        return [c for c in self.children if c.name.startswith("agent-")]

    @property
    def world_child(self) -> Child:
        return next(c for c in self.children if c.name == "world")

    def crashed(self) -> list[Child]:
        """Children that exited on their own while they should be running."""
        return [c for c in self.children if c.process.poll() is not None]

    def stop(self, timeout: float = 20.0) -> dict[str, int]:
        """SIGTERM the agents (they land and exit), then the world; SIGKILL stragglers."""
        codes: dict[str, int] = {}
        self._terminate(self.agent_children, timeout, codes)
        self._terminate([c for c in self.children if c.name == "world"], 5.0, codes)
        for c in self.children:
            c.log_file.close()
        return codes

    @staticmethod
    def _terminate(children: list[Child], timeout: float, codes: dict[str, int]) -> None:
        for c in children:
            if c.process.poll() is None:
                c.process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for c in children:
            try:
                c.process.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                LOG.warning("%s (pid %d) did not stop in %.0f s: killing it", c.name, c.pid, timeout)
                c.process.kill()
                c.process.wait()
            codes[c.name] = c.process.returncode

    def tail_logs(self, lines: int = 30) -> str:
        out = []
        for c in self.children:
            c.log_file.flush()
            text = c.log_path.read_text(errors="replace").splitlines()[-lines:]
            out.append(
                f"--- {c.name} (pid {c.pid}, exit {c.process.poll()}) {c.log_path}\n" + "\n".join(text)
            )
        return "\n".join(out)
