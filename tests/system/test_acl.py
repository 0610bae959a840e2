"""The access-control profile of deploy/acl/ (a router with the rules, every
process its client): only the operator's user may command the swarm; an authenticated
but unauthorised client's formation command is not applied, a client with a wrong
password is not connected at all."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from uavswarm.common.keys import Keys
from uavswarm.common.session import NetworkOptions, SessionError, open_session
from uavswarm.core.formation import Formation, Shape
from uavswarm.core.metrics import spacing
from uavswarm.core.types import AgentMode
from uavswarm.operator.launcher import LocalSwarm, free_port
from uavswarm.operator.observer import SwarmObserver

from .conftest import BIN, operator_cli, wait_for

pytestmark = [pytest.mark.system, pytest.mark.realtime]

REPO = Path(__file__).resolve().parents[2]


def profile(tmp: Path, port: int) -> Path:
    """deploy/acl/ with the dictionary path made absolute and the router on ``port``."""
    acl = tmp / "acl"
    shutil.copytree(REPO / "deploy" / "acl", acl)
    router = acl / "router.json5"
    text = router.read_text().replace('"deploy/acl/users.txt"', f'"{acl / "users.txt"}"')
    router.write_text(text.replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{port}"))
    client = acl / "client.json5"
    client.write_text(client.read_text().replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{port}"))
    (acl / "wrong.password").write_text("not-the-password\n")
    return acl


def creds(acl: Path, user: str, password: str | None = None) -> list[str]:
    pw = acl / f"{password or user}.password"
    return ["--config", str(acl / "client.json5"), "--user", user, "--password-file", str(pw)]


def test_only_the_operator_user_commands_the_swarm(swarm_name: str, tmp_path: Path) -> None:
    port = free_port()
    acl = profile(tmp_path, port)
    router_log = (tmp_path / "router.log").open("w")
    router = subprocess.Popen(
        [str(BIN / "uav-router"), "--config", str(acl / "router.json5")],
        stdout=router_log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
    )
    try:
        wait_for(lambda: _listening(port), 20.0, "the router listens")
        _run(acl, swarm_name, tmp_path)
    finally:
        router.terminate()
        assert router.wait(timeout=20) == 0
        router_log.close()
        if sys.exc_info()[0] is not None:
            print((tmp_path / "router.log").read_text()[-2000:])


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _run(acl: Path, swarm_name: str, tmp_path: Path) -> None:
    net = NetworkOptions(
        swarm=swarm_name,
        config=str(acl / "client.json5"),
        user="observer",
        password_file=str(acl / "observer.password"),
    )
    circle = Formation(Shape.CIRCLE, 0.8)
    with open_session(net) as session, SwarmObserver(session, Keys(swarm_name)) as obs:
        local = LocalSwarm(
            agents=3,
            net=net,
            out_dir=tmp_path / "logs",
            world_args=["--user", "world", "--password-file", str(acl / "world.password")],
            agent_args=["--user", "agent", "--password-file", str(acl / "agent.password")],
        )
        with local:
            try:
                assert obs.wait_until(lambda o: o.world_alive and len(o.alive_agents) == 3, 60.0), "swarm up"
                r = operator_cli("set-formation", "circle", "--swarm", swarm_name, *creds(acl, "operator"))
                assert r.returncode == 0, r.stderr

                def formed(o: SwarmObserver) -> bool:
                    st = o.live_states()
                    return (
                        len(st) == 3
                        and all(s.mode is AgentMode.IN_FORMATION for s in st.values())
                        and spacing(circle, [(s.pos[0], s.pos[1]) for s in st.values()]).max_error <= 0.05
                    )

                assert obs.wait_until(formed, 40.0), "the operator's circle is applied"
                applied = {s.epoch for s in obs.live_states().values()}
                assert len(applied) == 1

                # An authenticated peer that is not the operator: its command is dropped by every agent.
                r = operator_cli(
                    "set-formation",
                    "line",
                    "--alpha",
                    "0.5",
                    "--wait",
                    "3",
                    "--swarm",
                    swarm_name,
                    *creds(acl, "observer"),
                )

                def intruder_applied(o: SwarmObserver) -> bool:
                    st = o.live_states()
                    return {s.epoch for s in st.values()} != applied or any(
                        s.command is None or s.command.formation.shape is not Shape.CIRCLE
                        for s in st.values()
                    )

                assert not obs.wait_until(intruder_applied, 3.0), (r.stdout, r.stderr, obs.live_states())
                assert r.returncode == 1, (r.stdout, r.stderr)  # and it says that nothing was applied
                assert r.stderr.splitlines()[-1].endswith("in 3 s: the command was not applied"), r.stderr

                # A wrong password: the router refuses the link, so a client cannot even open.
                bad = NetworkOptions(
                    swarm=swarm_name,
                    config=net.config,
                    user="operator",
                    password_file=str(acl / "wrong.password"),
                )
                with pytest.raises(SessionError, match="Unable to connect"):
                    open_session(bad)
            except AssertionError:
                print(local.tail_logs(40))
                raise
        for c in local.children:
            assert c.process.poll() is not None
