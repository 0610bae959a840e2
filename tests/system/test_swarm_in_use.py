"""``operator up`` into a swarm name already running refuses before it starts anything
(operator/inuse.py): one line naming the swarm and what answered, exit 2; the running
swarm flies on, and another name still starts. Real time: whether the check hears the
swarm depends on zenoh's discovery within its wall-clock bound."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from uavswarm.common.keys import Keys
from uavswarm.common.session import NetworkOptions, open_session
from uavswarm.operator.observer import SwarmObserver

from .conftest import BIN, gone, print_logs, running_with, sim_time, wait_for, wait_wall

pytestmark = [pytest.mark.system, pytest.mark.realtime]


def _pids(out: Path) -> list[int]:
    """The pids ``operator up`` wrote to ``out``/processes.json (none if it wrote none)."""
    with contextlib.suppress(ValueError, OSError):
        return [int(p) for p in json.loads((out / "processes.json").read_text()).values()]
    return []


@contextlib.contextmanager
def operator_up(out: Path, *args: str) -> Iterator[tuple[subprocess.Popen[bytes], Path]]:
    """``operator up --out OUT ARGS`` in the background, its stderr in OUT.err; on failure
    that and every process log printed; whatever it started is killed at the end."""
    err_path = out.with_suffix(".err")
    with err_path.open("w") as err:
        proc = subprocess.Popen(
            [str(BIN / "operator"), "up", "--out", str(out), *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
        )
    try:
        yield proc, err_path
    except BaseException:
        print_logs(err_path, out.parent)
        raise
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in _pids(out):
            if not gone(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


def _second_up(out: Path, swarm: str, *flags: str) -> tuple[int | None, str]:
    """``operator up`` again on ``swarm``: its exit status within 60 s (None: it was still
    running, as the old code's second swarm flew on) and its stderr."""
    with operator_up(out, "--agents", "2", "--clock", "lockstep", "--swarm", swarm, *flags) as (proc, err):
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(60.0)
        return proc.poll(), err.read_text()


def test_up_into_a_running_swarm_refuses_and_the_swarm_flies_on(tmp_path: Path, swarm_name: str) -> None:
    first = tmp_path / "first"
    up_flags = ["--agents", "2", "--clock", "lockstep", "--swarm", swarm_name]
    with (
        operator_up(first, *up_flags) as (proc, err),
        open_session(NetworkOptions(swarm=swarm_name)) as session,
        SwarmObserver(session, Keys(swarm_name)) as obs,
    ):
        wait_for(lambda: "agents alive [1, 2]" in err.read_text(), 120.0, "the first swarm up")
        flying = sorted(running_with(swarm_name))
        assert len(flying) == 4, flying  # the operator, its world and two agents

        for topology in ("mesh", "router"):
            second = tmp_path / f"second-{topology}"
            code, text = _second_up(second, swarm_name, "--topology", topology)
            assert code == 2, text
            assert text.splitlines() == [
                f"operator: swarm {swarm_name} is already running: its world and agents 1, 2 answered; "
                "nothing was started (stop it first, or give another --swarm)"
            ], text
            assert not second.exists(), "a refused start made its run's directory"
            assert sorted(running_with(swarm_name)) == flying

        assert proc.poll() is None, err.read_text()
        now = sim_time(obs)
        wait_wall(
            obs,
            lambda o: sim_time(o) > now + 1.0 and o.world_alive and o.alive_agents == {1, 2},
            60.0,
            "the first swarm flying on after the refusals",
        )

        other = tmp_path / "other"
        other_flags = ["--agents", "1", "--clock", "lockstep", "--swarm", f"{swarm_name}-other"]
        with operator_up(other, *other_flags) as (other_proc, other_err):
            wait_for(lambda: "agents alive [1]" in other_err.read_text(), 120.0, "another swarm up beside it")
            other_proc.send_signal(signal.SIGINT)
            other_proc.wait(60.0)
            assert other_proc.returncode == 0, other_err.read_text()

        proc.send_signal(signal.SIGINT)
        proc.wait(60.0)
        assert proc.returncode == 0, err.read_text()
    assert [pid for pid in flying if not gone(pid)] == []
