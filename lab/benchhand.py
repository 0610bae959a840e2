"""``python -m uavswarm.lab.benchhand --agents N``: the swarm started by hand as the README
has it, measured as ``operator bench`` measures its real-time runs.

``uav-router``, then ``uav-world --agents N`` and N ``uav-agent --id i``, in that order and
none with another flag, so that each finds the router listening on this machine and is
its client (common/session.py ``resolved``); once every agent hovers, ``operator
set-formation circle --radius R`` with no flag either (R for spacing lambda, as the
bench's). Over the window after the command: the agents' ticks and radio latency and the
world's pace from their diagnostics (an observer with no network option, a client of
the router too), each agent's states as a peer outside the swarm hears them (listening
on 127.0.0.1, scouting on the loopback interface, nothing else), the seconds until the
circle forms; then ``operator status --json``. The processes are stopped as by hand:
SIGINT to each agent (they land and exit), then to the world and the router.

It needs this machine's router port to itself: with something listening on it already
it refuses (exit 2). The result is printed as JSON (``--json`` writes it too); the exit
status is 0 when it measured, whatever the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from uavswarm.common.keys import Keys
from uavswarm.common.runtime import Interrupted, interrupt_on_signals, interrupts_deferred
from uavswarm.common.session import LOCAL_ROUTER, NetworkOptions, as_peer, open_session, router_listening
from uavswarm.lab.benchcollect import HeardStates, heard_rates
from uavswarm.lab.benchruns import circle, formed_after, hovering, observed, progress
from uavswarm.lab.procstat import core_probe, cpu_steal, steal_percent
from uavswarm.operator.launcher import listening
from uavswarm.operator.timing import agent_tick_summary, radio_summary

if TYPE_CHECKING:
    from uavswarm.lab.bench import BenchOptions

BIN = Path(sys.executable).parent
"""Where this interpreter's console scripts are (``uav-world``, ``uav-agent``, ...)."""


@dataclass
class ByHand:
    """The processes started as by hand, each with its log in ``logs``."""

    logs: Path
    procs: list[tuple[str, subprocess.Popen[bytes], IO[bytes]]] = field(default_factory=list)

    def start(self, name: str, *command: str) -> subprocess.Popen[bytes]:
        log = (self.logs / f"{name}.log").open("wb")
        with interrupts_deferred():  # the process started is the process the cleanup stops
            proc = subprocess.Popen(
                [str(BIN / command[0]), *command[1:]],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
            self.procs.append((name, proc, log))
        return proc

    def stop(self) -> dict[str, int]:
        """SIGINT the agents, then the world, then the router, each group waited for (30 s,
        then killed); the exit status of each."""
        groups = [
            [p for p in self.procs if p[0].startswith("agent-")],
            [p for p in self.procs if p[0] == "world"],
            [p for p in self.procs if p[0] == "router"],
        ]
        try:
            for group in groups:
                for _, proc, _ in group:
                    if proc.poll() is None:
                        proc.send_signal(signal.SIGINT)
                deadline = time.monotonic() + 30.0
                for _, proc, _ in group:
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        proc.wait(max(0.1, deadline - time.monotonic()))
        finally:
            for _, proc, log in self.procs:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
                log.close()
        return {name: proc.returncode for name, proc, _ in self.procs}

    def crashed(self) -> list[str]:
        return [name for name, proc, _ in self.procs if proc.poll() is not None]

    def clients(self) -> int:
        """How many of the world and the agents say they are clients of the router here."""
        line = f"a client of the router on tcp/{LOCAL_ROUTER[0]}:{LOCAL_ROUTER[1]}, found listening"
        return sum(
            line in (self.logs / f"{name}.log").read_text(errors="replace")
            for name, _, _ in self.procs
            if name != "router"
        )


def by_hand_run(n: int, logs: Path, measure: float = 15.0, converge: float = 60.0) -> dict[str, Any]:
    """The swarm of ``n`` started by hand, commanded to the circle and measured over
    ``measure`` seconds from the command; the circle waited for ``converge`` seconds at most."""
    logs.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = {"agents": n, "core_probe_ms": core_probe()}
    hand = ByHand(logs)
    net = NetworkOptions()
    outside = HeardStates()
    formation = circle(n)
    try:
        t0 = time.monotonic()
        if not listening(LOCAL_ROUTER[1], hand.start("router", "uav-router"), 20.0):
            raise RuntimeError("uav-router did not listen within 20 s")
        hand.start("world", "uav-world", "--agents", str(n))
        for i in range(1, n + 1):
            hand.start(f"agent-{i}", "uav-agent", "--id", str(i))
        with (
            open_session(as_peer(NetworkOptions(swarm=net.swarm))) as peer,
            observed(net) as (obs, col),
        ):
            heard = peer.declare_subscriber(Keys(net.swarm).agent_state_any, outside.on_state)
            if not obs.wait_until(lambda o: hovering(n)(o) or bool(hand.crashed()), 30.0 + 3.0 * n):
                raise RuntimeError(f"the swarm of {n} did not hover within {30 + 3 * n} s")
            if hand.crashed():
                raise RuntimeError(f"processes exited early: {hand.crashed()}")
            result["hover_after_s"] = round(time.monotonic() - t0, 1)
            progress(f"by hand, N = {n}: all hover after {result['hover_after_s']} s")
            steal0, t_cmd = cpu_steal(), time.monotonic()
            outside.by_agent.clear()
            outside.counting = True
            command = _operator("set-formation", "circle", "--radius", f"{formation.radius:.4f}")
            result["set_formation_exit"] = command.returncode
            circle_s = formed_after(obs, formation, n, t_cmd, t_cmd + measure)
            # A fixed window on purpose: this is a measurement, not a test condition.
            time.sleep(max(0.0, t_cmd + measure - time.monotonic()))
            t_end = time.monotonic()
            outside.counting = False
            heard.undeclare()
            if circle_s is None:  # not within the window: waited for on, until ``converge``
                circle_s = formed_after(obs, formation, n, t_cmd, t_cmd + converge)
            result["circle_after_s"] = round(circle_s, 1) if circle_s is not None else None
        result["cpu_steal_percent"] = steal_percent(steal0, cpu_steal())
        result["states_heard_outside_hz"] = heard_rates(outside.by_agent, t_end - t_cmd, n)
        agents = col.windows("agent", t_cmd, t_end)
        result["agent_ticks"] = agent_tick_summary(agents)
        result["radio_latency"] = radio_summary(agents)
        result["world"] = col.world_figures(t_cmd, t_end)
        status = _operator("status", "--json")
        result["status_exit"] = status.returncode
        table = json.loads(status.stdout) if status.returncode == 0 else {}
        result["status_alive"] = len(table["alive"]) if table else None
        # Whether the status's own reading of the diagnostics says real time holds.
        result["status_held"] = table["timing"]["held"] if table else None
        result["clients_of_the_router"] = hand.clients()
    finally:
        codes = hand.stop()
    result["exit_codes"] = codes
    return result


def hand_run(n: int, base: NetworkOptions, opts: BenchOptions) -> dict[str, Any]:
    """``by_hand_run`` as ``operator bench`` makes it, its logs under ``opts.runs_dir``;
    RuntimeError when this machine's router port is taken. ``base`` is not used: by hand
    there is no network option, so the swarm is ``default`` on this machine's router."""
    if router_listening():
        raise RuntimeError(_taken())
    progress(f"started by hand, N = {n}: uav-router, uav-world and {n} uav-agent, no network flag")
    return by_hand_run(n, opts.runs_dir / f"by-hand-{n}", opts.measure, opts.converge)


def _taken() -> str:
    return (
        f"something listens on {LOCAL_ROUTER[0]}:{LOCAL_ROUTER[1]} already; "
        "the swarm started by hand needs the router port to itself"
    )


def _operator(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "operator"), *args], capture_output=True, text=True, timeout=60.0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m uavswarm.lab.benchhand",
        description="Start the swarm by hand as the README has it (no network flag), command the "
        "circle with operator set-formation and measure it as operator bench measures its runs.",
    )
    p.add_argument("--agents", type=int, default=32, help="N")
    p.add_argument("--measure", type=float, default=15.0, help="statistics window after the command [s]")
    p.add_argument("--logs", type=Path, default=Path("runs/by-hand"), help="the processes' logs")
    p.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = p.parse_args(argv)
    if args.agents < 2:
        p.error(f"--agents must be 2 or more, got {args.agents}")
    if not args.measure > 0.0:
        p.error(f"--measure must be a positive number of seconds, got {args.measure}")
    if router_listening():
        print(f"benchhand: {_taken()}", file=sys.stderr)
        return 2
    interrupt_on_signals()
    try:
        result = by_hand_run(args.agents, args.logs, args.measure)
    except Interrupted as exc:
        print(f"benchhand: stopped by {exc.name}: its processes are stopped", file=sys.stderr)
        return 128 + exc.signum
    except RuntimeError as exc:
        print(f"benchhand: {exc}; the processes' logs are in {args.logs}", file=sys.stderr)
        return 1
    text = json.dumps(result, indent=1)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
