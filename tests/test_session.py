"""The zenoh configuration keeps every packet on this machine unless told otherwise."""

from __future__ import annotations

import argparse
import json
import socket
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from uavswarm.common import router
from uavswarm.common.session import (
    NetworkOptions,
    SessionError,
    add_network_arguments,
    as_argv,
    as_peer,
    build_config,
    closed_within,
    open_session,
    options_from_args,
    resolved,
    router_listening,
)

DEPLOY = Path(__file__).resolve().parents[1] / "deploy" / "zenoh"


def test_default_config_stays_on_loopback() -> None:
    cfg = build_config(NetworkOptions())
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(cfg.get_json("scouting/multicast/interface")) == "lo"
    assert json.loads(cfg.get_json("mode")) == "peer"


@pytest.fixture
def listening() -> Iterator[tuple[str, int]]:
    """A port of 127.0.0.1 that accepts connections, as a router's does."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield ("127.0.0.1", s.getsockname()[1])


def _closed_port() -> tuple[str, int]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return ("127.0.0.1", s.getsockname()[1])  # closed as it returns: nothing listens


def test_given_no_network_option_a_process_is_a_client_of_the_router_listening_here(
    listening: tuple[str, int],
) -> None:
    opts = NetworkOptions(swarm="lab", lease_ms=1000)  # the lease is not a network option
    client = resolved(opts, router=listening)
    endpoint = f"tcp/127.0.0.1:{listening[1]}"
    assert client == NetworkOptions(
        swarm="lab", mode="client", connect=(endpoint,), no_multicast=True, lease_ms=1000
    )
    cfg = build_config(client)
    assert json.loads(cfg.get_json("mode")) == "client"
    assert json.loads(cfg.get_json("connect/endpoints")) == [endpoint]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False


def test_with_no_router_listening_a_process_is_a_peer_of_the_mesh() -> None:
    opts = NetworkOptions(swarm="lab")
    assert not router_listening(_closed_port())
    assert resolved(opts, router=_closed_port()) is opts
    assert json.loads(build_config(opts).get_json("mode")) == "peer"


def test_any_network_option_keeps_the_options_as_given(listening: tuple[str, int]) -> None:
    assert router_listening(listening)
    for given in (
        NetworkOptions(mode="peer"),
        NetworkOptions(connect=("tcp/10.0.0.2:7447",)),
        NetworkOptions(listen=("tcp/127.0.0.1:0",)),
        NetworkOptions(config="zenoh.json5"),
        NetworkOptions(no_multicast=True),
        NetworkOptions(user="agent", password_file="pw"),
    ):
        assert resolved(given, router=listening) is given
        assert as_peer(given) is given
    peer = as_peer(NetworkOptions(swarm="lab"))
    assert peer == NetworkOptions(swarm="lab", mode="peer")
    assert resolved(peer, router=listening) is peer


def test_a_listener_that_is_no_router_is_said_with_the_way_out(
    listening: tuple[str, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Something else on the router's port: the session does not open (zenoh gives up on the
    handshake after its timeout, replaced here), and the error names the port and --mode peer."""
    from uavswarm.common import session as session_module

    monkeypatch.setattr(session_module, "resolved", lambda opts: resolved(opts, router=listening))

    def refused(_: object) -> None:
        raise zenoh.ZError("Unable to connect to any of [tcp/127.0.0.1:7447]")

    monkeypatch.setattr(session_module.zenoh, "open", refused)
    with pytest.raises(SessionError) as caught:
        open_session(NetworkOptions())
    endpoint = f"tcp/127.0.0.1:{listening[1]}"
    said = f"the router found listening on {endpoint} took no client: --mode peer for the mesh"
    assert said in caught.value.reason
    with pytest.raises(SessionError) as plain:
        open_session(NetworkOptions(mode="peer"))
    assert "--mode peer" not in plain.value.reason


def test_flags_layer_over_defaults() -> None:
    opts = NetworkOptions(connect=("tcp/127.0.0.1:7447",), no_multicast=True, lease_ms=1000)
    cfg = build_config(opts)
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("transport/link/tx/lease")) == 1000


def test_argv_round_trip() -> None:
    p = argparse.ArgumentParser()
    add_network_arguments(p)
    opts = NetworkOptions(swarm="lab", connect=("tcp/127.0.0.1:1",), lease_ms=500, no_multicast=True)
    assert options_from_args(p.parse_args(as_argv(opts))) == opts


def test_bad_lease_rejected() -> None:
    p = argparse.ArgumentParser()
    add_network_arguments(p)
    with pytest.raises(ValueError, match="lease"):
        options_from_args(p.parse_args(["--lease-ms", "5"]))


def _parse(argv: list[str]) -> NetworkOptions:
    p = argparse.ArgumentParser()
    add_network_arguments(p)
    return options_from_args(p.parse_args(argv))


def test_zenoh_config_environment_names_the_file(monkeypatch: pytest.MonkeyPatch) -> None:
    client = str(DEPLOY / "router-client.json5")
    monkeypatch.setenv("ZENOH_CONFIG", client)
    opts = _parse([])
    assert opts.config == client
    cfg = build_config(opts)
    assert json.loads(cfg.get_json("mode")) == "client"
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/router:7447"]
    # --config wins over the environment.
    peer = str(DEPLOY / "lan-peer.json5")
    assert _parse(["--config", peer]).config == peer
    assert json.loads(build_config(_parse(["--config", peer])).get_json("mode")) == "peer"


@pytest.mark.parametrize("content", [None, "{ mode: "], ids=["missing", "unparsable"])
def test_bad_config_file_is_a_usage_error(
    content: str | None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    path = tmp_path / "zenoh.json5"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ValueError, match=f"zenoh configuration {path}") as err:
        _parse(["--config", str(path)])
    assert ".rs:" not in str(err.value)


@pytest.mark.parametrize("flag", ["--connect", "--listen"])
def test_a_malformed_endpoint_is_a_usage_error(flag: str) -> None:
    with pytest.raises(ValueError, match=f"^{flag} garbage: Endpoints must be of the form <protocol>") as err:
        build_config(_parse([flag, "garbage"]))
    assert str(err.value).endswith(": garbage")  # no Rust wrapping, no source location


def test_a_session_zenoh_cannot_open_ends_the_program_with_one_line() -> None:
    """An endpoint in use, or no router to reach: exit status 1 and zenoh's reason, no traceback."""
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        with pytest.raises(SessionError) as err:
            open_session(_parse(["--listen", f"tcp/127.0.0.1:{port}", "--no-multicast"]))
    assert err.value.code == f"{Path(sys.argv[0]).name}: cannot open the zenoh session: {err.value.reason}"
    assert "Address already in use" in err.value.reason and " at /" not in err.value.reason
    assert isinstance(err.value, SystemExit)  # uncaught: the message on stderr, exit status 1
    with pytest.raises(SessionError, match="Unable to connect to any of"):
        open_session(_parse(["--mode", "client", "--connect", "tcp/127.0.0.1:1", "--no-multicast"]))


def test_the_router_refuses_a_malformed_endpoint_and_a_bad_port(capfd: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as usage:
        router.main(["-l", "bogus"])
    assert usage.value.code == 2
    assert (
        capfd.readouterr()
        .err.splitlines()[-1]
        .startswith("uav-router: error: --listen bogus: Endpoints must be of the form")
    )
    with pytest.raises(SessionError, match="invalid port value"):
        router.main(["-l", "tcp/127.0.0.1:99999"])


def test_a_password_file_not_text_is_named(tmp_path: Path) -> None:
    path = tmp_path / "pw"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match=f"--password-file {path}: not UTF-8 text"):
        build_config(_parse(["--user", "u", "--password-file", str(path)]))


class _Session:
    """A session whose close blocks until ``release`` is set, or raises."""

    def __init__(self, block: bool = False, fail: bool = False) -> None:
        self.release, self.block, self.fail, self.closed = threading.Event(), block, fail, False

    def close(self) -> None:
        if self.block:
            self.release.wait()
        if self.fail:
            raise RuntimeError("transport gone")
        self.closed = True


def test_a_close_that_hangs_is_given_up_on() -> None:
    hung = _Session(block=True)
    try:
        assert closed_within(hung, 0.2) is False
        assert not hung.closed
    finally:
        hung.release.set()


def test_a_close_that_ends_or_fails_is_waited_for() -> None:
    ok, failing = _Session(), _Session(fail=True)
    assert closed_within(ok, 5.0) is True and ok.closed
    assert closed_within(failing, 5.0) is True and not failing.closed
