"""One helper that gives every program the same network flags and zenoh configuration.

Layering, lowest first: built-in defaults that keep every packet on this machine
(peer mode, listen on 127.0.0.1, multicast scouting on the loopback interface
only; or, when a router listens on this machine's 127.0.0.1:7447 and no network
option is given at all, a client of it: ``resolved``), then the JSON5 file of
``--config`` or, without it, of the ``ZENOH_CONFIG`` environment variable (zenoh's
own convention; the file replaces the defaults when given; docker-compose.yml sets
it), then ``--mode``, ``--connect`` and ``--listen``, then ``--lease-ms``, then
``--user`` / ``--password-file`` (zenoh's user/password authentication; the
dictionary of accepted users and the access-control rules come from the
``--config`` file, see deploy/acl/ and docs/protocol.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import socket
import sys
import threading
from dataclasses import dataclass, replace
from typing import Protocol

import zenoh

from uavswarm.common.keys import validate_swarm

LOG = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/127.0.0.1:0"
LOCAL_ROUTER = ("127.0.0.1", 7447)
"""Where this machine's router listens, if it runs one: ``uav-router``'s default, and
zenohd's. A process given no network option is its client when it listens."""
PROBE_TIMEOUT = 0.2
"""The longest wait for the local router's port to accept a connection [s]; on the
loopback a port nothing listens on refuses at once."""
CONFIG_ENV = "ZENOH_CONFIG"
"""Environment variable naming the zenoh configuration file when --config is not given."""


@dataclass(frozen=True, slots=True)
class NetworkOptions:
    swarm: str = "default"
    mode: str | None = None
    """zenoh's session mode; None: the --config file's, or peer without one."""
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config: str | None = None
    lease_ms: int | None = None
    """Zenoh transport lease [ms]; peers see this process gone this long after it freezes."""
    no_multicast: bool = False
    user: str | None = None
    password_file: str | None = None


def network_given(opts: NetworkOptions) -> bool:
    """Whether ``opts`` gives a zenoh network option: a mode, endpoints, a config file
    (``--config`` or ``ZENOH_CONFIG``), multicast off or a user."""
    return bool(opts.mode or opts.connect or opts.listen or opts.config or opts.no_multicast or opts.user)


def router_listening(address: tuple[str, int] = LOCAL_ROUTER, timeout: float = PROBE_TIMEOUT) -> bool:
    """Whether something accepts TCP connections at ``address`` (a router, on this machine)."""
    try:
        with socket.create_connection(address, timeout=timeout):
            return True
    except OSError:
        return False


def resolved(opts: NetworkOptions, router: tuple[str, int] = LOCAL_ROUTER) -> NetworkOptions:
    """``opts`` as the session opens them. Given no network option at all, a process is a
    client of the router listening on this machine at ``router`` when one does (every
    message then goes through it: from 32 processes the topology that holds the most,
    docs/scaling.md), else ``opts`` unchanged: a peer of the mesh, found by scouting on
    the loopback. Any network option (``--mode peer`` among them) keeps ``opts`` as given."""
    if network_given(opts) or not router_listening(router):
        return opts
    host, port = router
    return replace(opts, mode="client", connect=(f"tcp/{host}:{port}",), no_multicast=True)


def as_peer(opts: NetworkOptions) -> NetworkOptions:
    """``opts``, a peer of the mesh when they give no network option, whatever router
    listens on this machine (``resolved``)."""
    return opts if network_given(opts) else replace(opts, mode="peer")


def add_network_arguments(parser: argparse.ArgumentParser, *, suppress_defaults: bool = False) -> None:
    """Add --swarm, --mode, --connect, --listen, --config, --lease-ms, --no-multicast.

    With ``suppress_defaults`` the flags leave the namespace untouched when not
    given, so that a subcommand parser does not overwrite values given before it.
    """
    default = argparse.SUPPRESS if suppress_defaults else None
    group = parser.add_argument_group("network (zenoh)")
    group.add_argument(
        "--swarm",
        default=default if suppress_defaults else "default",
        help="swarm name; swarms on one network never mix (default: default)",
    )
    group.add_argument(
        "--mode",
        choices=("peer", "client"),
        default=default if suppress_defaults else None,
        help="zenoh session mode (default: the --config file's, else a client of the router on "
        "tcp/127.0.0.1:7447 if one listens there, else peer)",
    )
    group.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        default=default,
        help="zenoh endpoint to connect to, e.g. tcp/10.0.0.2:7447 (repeatable)",
    )
    group.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        default=default,
        help=f"zenoh endpoint to listen on (repeatable; default: {DEFAULT_LISTEN})",
    )
    group.add_argument(
        "--config",
        metavar="FILE",
        default=default,
        help=f"zenoh JSON5 configuration file (default: ${CONFIG_ENV} if set)",
    )
    group.add_argument(
        "--lease-ms",
        type=int,
        metavar="MS",
        default=default,
        help="zenoh transport lease in ms (zenoh's default is 10000)",
    )
    group.add_argument(
        "--user", metavar="NAME", default=default, help="zenoh user (user/password authentication)"
    )
    group.add_argument(
        "--password-file", metavar="FILE", default=default, help="file whose first line is the zenoh password"
    )
    group.add_argument(
        "--no-multicast",
        action="store_true",
        default=default if suppress_defaults else False,
        help="disable multicast scouting (use --connect)",
    )


def options_from_args(args: argparse.Namespace) -> NetworkOptions:
    opts = NetworkOptions(
        swarm=validate_swarm(getattr(args, "swarm", None) or "default"),
        mode=getattr(args, "mode", None),
        connect=tuple(getattr(args, "connect", None) or ()),
        listen=tuple(getattr(args, "listen", None) or ()),
        config=getattr(args, "config", None) or os.environ.get(CONFIG_ENV) or None,
        lease_ms=getattr(args, "lease_ms", None),
        no_multicast=bool(getattr(args, "no_multicast", False)),
        user=getattr(args, "user", None),
        password_file=getattr(args, "password_file", None),
    )
    if (opts.user is None) != (opts.password_file is None):
        raise ValueError("--user and --password-file go together")
    if opts.lease_ms is not None and opts.lease_ms < 100:
        raise ValueError(f"--lease-ms must be >= 100, got {opts.lease_ms}")
    build_config(opts)  # a missing or broken configuration file is a usage error, now
    return opts


def as_argv(opts: NetworkOptions) -> list[str]:
    """The command-line flags that reproduce ``opts`` in a child process."""
    argv = ["--swarm", opts.swarm]
    if opts.mode is not None:
        argv += ["--mode", opts.mode]
    for e in opts.connect:
        argv += ["--connect", e]
    for e in opts.listen:
        argv += ["--listen", e]
    if opts.config:
        argv += ["--config", opts.config]
    if opts.lease_ms is not None:
        argv += ["--lease-ms", str(opts.lease_ms)]
    if opts.no_multicast:
        argv.append("--no-multicast")
    if opts.user is not None and opts.password_file is not None:
        argv += ["--user", opts.user, "--password-file", opts.password_file]
    return argv


def zenoh_reason(exc: object) -> str:
    """zenoh's error message without the Rust source location it ends with."""
    return str(exc).split(" at /", 1)[0]


def endpoint_reason(exc: zenoh.ZError) -> str:
    """Why zenoh refused an endpoint of the configuration: its message is wrapped in the
    Rust error's, unwrapped here."""
    wrapped = re.search(r'msg: "(.*?)"', str(exc))
    return zenoh_reason(exc if wrapped is None else wrapped.group(1))


def build_config(opts: NetworkOptions) -> zenoh.Config:
    """The zenoh configuration of ``opts`` (see the module docstring for the layering)."""
    if opts.config:
        try:
            cfg = zenoh.Config.from_file(opts.config)
        except zenoh.ZError as exc:
            raise ValueError(f"zenoh configuration {opts.config}: {zenoh_reason(exc)}") from None
    else:
        cfg = zenoh.Config()
        cfg.insert_json5("listen/endpoints", json.dumps([DEFAULT_LISTEN]))
        # zenoh's default scouts on the first non-loopback interface: keep it on lo.
        cfg.insert_json5("scouting/multicast/interface", json.dumps("lo"))
    if opts.mode is not None or not opts.config:
        cfg.insert_json5("mode", json.dumps(opts.mode or "peer"))
    for flag, key, endpoints in (
        ("--connect", "connect/endpoints", opts.connect),
        ("--listen", "listen/endpoints", opts.listen),
    ):
        if endpoints:
            try:
                cfg.insert_json5(key, json.dumps(list(endpoints)))
            except zenoh.ZError as exc:
                raise ValueError(f"{flag} {' '.join(endpoints)}: {endpoint_reason(exc)}") from None
    if opts.no_multicast:
        cfg.insert_json5("scouting/multicast/enabled", "false")
    if opts.lease_ms is not None:
        cfg.insert_json5("transport/link/tx/lease", str(opts.lease_ms))
    if opts.user is not None and opts.password_file is not None:
        try:
            with open(opts.password_file, encoding="utf-8") as f:
                password = f.readline().strip()
        except OSError as exc:
            raise ValueError(f"--password-file {opts.password_file}: {exc.strerror}") from None
        except UnicodeDecodeError:
            raise ValueError(f"--password-file {opts.password_file}: not UTF-8 text") from None
        if not password:
            raise ValueError(f"--password-file {opts.password_file} is empty")
        cfg.insert_json5("transport/auth/usrpwd/user", json.dumps(opts.user))
        cfg.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    return cfg


class SessionError(SystemExit):
    """zenoh could not open the session: an endpoint to listen on is in use, no router or
    peer to connect to is reachable, the router refused the password.  No process of the
    swarm can go on without its session, so this ends the program where nothing catches
    it, with one line on stderr and exit status 1 (``SystemExit`` with a message)."""

    def __init__(self, reason: str) -> None:
        program = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "uavswarm"
        super().__init__(f"{program}: cannot open the zenoh session: {reason}")
        self.reason = reason
        """zenoh's message, without its source location."""


def open_session(opts: NetworkOptions) -> zenoh.Session:
    """Open a zenoh session on ``resolved(opts)``; use it as a context manager.  SessionError
    when zenoh cannot."""
    zenoh.try_init_log_from_env()
    given = opts
    opts = resolved(opts)
    if opts is not given:
        LOG.info("a client of the router on %s, found listening (--mode peer: the mesh)", opts.connect[0])
    try:
        session = zenoh.open(build_config(opts))
    except zenoh.ZError as exc:
        reason = zenoh_reason(exc)
        if opts is not given:
            # A program that is no zenoh router, or a router that refuses this process (its
            # access control): either way, the way out is the same.
            found = opts.connect[0]
            reason += f" (the router found listening on {found} took no client: --mode peer for the mesh)"
        raise SessionError(reason) from None
    LOG.debug("zenoh session %s open (swarm %s)", session.zid(), opts.swarm)
    return session


class Closable(Protocol):
    def close(self) -> None: ...


def closed_within(session: Closable, seconds: float) -> bool:
    """``session.close()``, waited for at most ``seconds`` [wall]; whether it ended.

    zenoh's close waits for its transports to close, and has been seen to hang when
    the peers close theirs at the same moment (every process of a swarm stopped at
    once; eclipse-zenoh/zenoh#1267, #2675).  Here it runs on a daemon thread, so that a
    process told to stop can stop; what the close raises is logged."""

    def close() -> None:
        try:
            session.close()
        except Exception as exc:  # a close that fails leaves nothing to keep
            LOG.warning("zenoh session close: %s", zenoh_reason(exc))

    t = threading.Thread(target=close, name="zenoh-close", daemon=True)
    t.start()
    t.join(seconds)
    return not t.is_alive()
