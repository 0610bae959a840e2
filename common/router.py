"""``uav-router``: a zenoh router for deployments that route through one node.

Run it with the access-control profile (deploy/acl/router.json5) so that the
router, which every client connects to, authenticates each one by user and
password and enforces the rules on what each may put; or without ``--config``
as this machine's router: on 127.0.0.1:7447, scouting on the loopback interface, so
that a peer confined to the machine finds it, and every process of the swarm started
with no network option is its client (common/session.py ``resolved``). It declares
nothing itself. It takes
zenohd's ``-c`` and ``-l`` flags, so that the command of docker-compose.yml's
router service (the eclipse/zenoh image) runs on it where there is no Docker
(tests/system/test_netns.py).  Told to stop (SIGTERM, SIGINT), it closes its session
and exits, waiting at most ``CLOSE_WAIT`` for zenoh's close, which can hang when every
process of a swarm stops at once.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading

import zenoh

from uavswarm.common.runtime import install_stop_handlers, setup_logging
from uavswarm.common.session import SessionError, closed_within, endpoint_reason, zenoh_reason

CLOSE_WAIT = 5.0
"""How long [s] a stopping router waits for zenoh's close before it exits without it."""
STOP_POLL = 0.5
"""How often [s] the router's main thread wakes to see whether it was told to stop."""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="uav-router", description=__doc__.splitlines()[0])
    # -c and -l are zenohd's own flags: the compose file's router command runs on either.
    p.add_argument(
        "-c", "--config", metavar="FILE", default=None, help="zenoh JSON5 configuration (mode router)"
    )
    p.add_argument(
        "-l",
        "--listen",
        metavar="ENDPOINT",
        action="append",
        default=None,
        help="endpoint to listen on (repeatable; default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--log-level", default="INFO")
    args = p.parse_args(argv)
    log = setup_logging("router", args.log_level)
    try:
        cfg = zenoh.Config.from_file(args.config) if args.config else zenoh.Config()
    except zenoh.ZError as exc:
        p.error(f"--config {args.config}: {zenoh_reason(exc)}")
    cfg.insert_json5("mode", json.dumps("router"))
    if args.listen or not args.config:
        try:
            cfg.insert_json5("listen/endpoints", json.dumps(args.listen or ["tcp/127.0.0.1:7447"]))
        except zenoh.ZError as exc:
            p.error(f"--listen {' '.join(args.listen or ())}: {endpoint_reason(exc)}")
    if not args.config:
        cfg.insert_json5("scouting/multicast/interface", json.dumps("lo"))
    stop = threading.Event()
    install_stop_handlers(stop)
    zenoh.try_init_log_from_env()
    try:
        session = zenoh.open(cfg)
    except zenoh.ZError as exc:
        raise SessionError(zenoh_reason(exc)) from None
    try:
        log.info("router %s up", session.zid())
        # A timed wait, as in every other process: the stop's handler runs on the main
        # thread, which an untimed wait may not leave when the signal lands on one of
        # zenoh's threads.
        while not stop.wait(STOP_POLL):
            pass
    finally:
        if not closed_within(session, CLOSE_WAIT):
            # It holds no state: exit rather than hang past the stop (docker's, or a test's, SIGKILL).
            log.warning("zenoh's close did not end within %.0f s: exiting without it", CLOSE_WAIT)
            logging.shutdown()
            os._exit(0)
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
