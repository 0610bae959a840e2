"""The compose file's services as separate hosts without Docker: docker-compose.yml as
``docker-compose config`` resolves it (Docker Compose v2 from PyPI's compose-go, no engine
needed), each service's command exactly as compose would run it (entrypoint + command,
environment, working directory), and ``Hosts``, which runs them, or any command, each in
a network namespace of a ``Lan`` (tests/system/netns.py), logging to a file of its own.
The image's working directory /app is this checkout; the router service's image
(eclipse/zenoh, whose entrypoint is zenohd) is stood in for by ``uav-router``, which
takes zenohd's ``-l`` flag, so the service's own command line runs."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest

from .conftest import BIN, wait_for
from .netns import Lan, unavailable

ROOT = Path(__file__).resolve().parents[2]
COMPOSE_FILE = ROOT / "docker-compose.yml"
APP = "/app"
"""The image's working directory (Dockerfile WORKDIR): this checkout here."""


def compose_binary() -> Path:
    """compose-go's Go binary itself: its ``docker-compose`` console script drops the
    exit status (a file compose rejects still exits 0 through it)."""
    spec = importlib.util.find_spec("compose")
    assert spec is not None and spec.origin, "compose-go is not installed (it is in the dev extra)"
    binary = Path(spec.origin).parent / "docker-compose"
    assert binary.is_file(), binary
    return binary


def compose_config(path: Path = COMPOSE_FILE, env: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The file as ``docker-compose config`` resolves it (every profile enabled)."""
    base = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"}
    r = subprocess.run(
        [str(compose_binary()), "-f", str(path), "--profile", "*", "config", "--format", "json"],
        capture_output=True,
        text=True,
        timeout=30,
        env={**base, **(env or {})},
        cwd=path.parent,
    )
    if r.returncode != 0:
        raise ValueError(f"docker-compose config rejected {path}: {r.stderr.strip()}")
    config: dict[str, Any] = json.loads(r.stdout)
    return config


def service_command(service: Mapping[str, Any], *extra: str) -> list[str]:
    """What the container runs: entrypoint + command (``extra`` replaces the command,
    as ``docker compose run SERVICE ARGS`` does)."""
    if str(service.get("image", "")).startswith("eclipse/zenoh"):
        entrypoint = [str(BIN / "uav-router")]  # the image's zenohd, stood in for
    else:
        entrypoint = list(service.get("entrypoint") or [])
    return entrypoint + (list(extra) if extra else list(service.get("command") or []))


def service_env(service: Mapping[str, Any]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "ZENOH_CONFIG"}
    env.update({k: str(v) for k, v in (service.get("environment") or {}).items()})
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def service_cwd(service: Mapping[str, Any]) -> Path:
    wd = str(service.get("working_dir") or APP)
    assert wd.startswith(APP), f"working_dir {wd} is outside the image's {APP}"
    return ROOT / wd.removeprefix(APP).lstrip("/")


class Hosts:
    """The compose services running, one per namespace, each logging to its own file (or,
    with ``start_in`` and ``run_in``, any command in any namespace of ``lan``)."""

    def __init__(self, lan: Lan, services: Mapping[str, Any], logs: Path) -> None:
        self.lan, self.services, self.logs = lan, services, logs
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        logs.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, *more: str) -> subprocess.Popen[bytes]:
        """Start service ``name`` as the file resolves it, ``more`` flags after its command."""
        svc = self.services[name]
        return self.start_in(
            name, name, [*service_command(svc), *more], env=service_env(svc), cwd=service_cwd(svc)
        )

    def start_in(
        self,
        host: str,
        name: str,
        command: Sequence[str],
        env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
    ) -> subprocess.Popen[bytes]:
        """Start ``command`` in ``host``'s namespace as process ``name``, logging to ``name``.log."""
        with open(self.logs / f"{name}.log", "wb") as log:
            p = subprocess.Popen(
                self.lan.argv(host, command),
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                cwd=cwd,
            )
        self.procs[name] = p
        return p

    def run(self, name: str, *args: str, timeout: float) -> subprocess.CompletedProcess[str]:
        """``docker compose run --rm NAME ARGS``: the service's entrypoint with ``args``."""
        svc = self.services[name]
        return self.run_in(
            name, service_command(svc, *args), timeout, env=service_env(svc), cwd=service_cwd(svc)
        )

    def run_in(
        self,
        host: str,
        command: Sequence[str],
        timeout: float,
        env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
    ) -> subprocess.CompletedProcess[str]:
        """``command`` run to its end in ``host``'s namespace."""
        return subprocess.run(
            self.lan.argv(host, command),
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
            env=env,
            cwd=cwd,
        )

    def wait_log(self, name: str, text: str, timeout: float) -> None:
        log = self.logs / f"{name}.log"
        wait_for(
            lambda: text in log.read_text(errors="replace") or self.procs[name].poll() is not None,
            timeout,
            f"{name} logging {text!r}",
        )
        assert self.procs[name].poll() is None, f"{name} exited:\n{log.read_text(errors='replace')}"

    def stop(self) -> dict[str, int]:
        """SIGTERM (agents land first), then SIGKILL what is still running after 20 s."""
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 20.0
        codes = {}
        for name, p in self.procs.items():
            try:
                codes[name] = p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                # Where it is stuck, into its log (faulthandler: every thread's traceback).
                p.send_signal(signal.SIGQUIT)
                log = self.logs / f"{name}.log"

                def dumped(log: Path = log) -> bool:
                    return "most recent call first" in log.read_text(errors="replace")

                with contextlib.suppress(AssertionError):
                    wait_for(dumped, 5.0, f"{name}'s tracebacks")
                p.kill()
                codes[name] = p.wait()
        return codes

    def tail(self, lines: int = 40) -> str:
        return "\n".join(
            f"--- {log.name}\n" + "\n".join(log.read_text(errors="replace").splitlines()[-lines:])
            for log in sorted(self.logs.glob("*.log"))
        )


@contextlib.contextmanager
def one_box(logs: Path) -> Iterator[Hosts]:
    """One namespace ("box", its own 127.0.0.1:7447, no other test's) and the processes a
    test starts in it, every one stopped and the namespace removed afterwards, checked;
    skipped where namespaces cannot be made."""
    why = unavailable()
    if why:
        pytest.skip(why)
    lan = Lan(["box"])
    with lan:
        hosts = Hosts(lan, {}, logs)
        ok = False
        try:
            yield hosts
            ok = True
        finally:
            codes = hosts.stop()
            if not ok:
                print(hosts.tail())
        assert all(code == 0 for code in codes.values()), (codes, hosts.tail())
    assert lan.residue() == [], f"left behind: {lan.residue()}"
