"""Whether a swarm is already running: ``operator up`` asks before it starts one, so that
two worlds and two sets of agents never fly on one swarm's keys.

The swarm's world and agents each hold a liveliness token (common/keys.py ``alive_world``,
``alive_agent``); a liveliness get answers with those its session's peers and routers
know. A session's open returns once it has connected to the peers that answered its
first scouting, and the others follow within milliseconds: the get waits until the set
of peers and routers connected has held for SETTLE (at most DISCOVERY), so that it
reaches a whole mesh. A process that ended took its token with it, and so did one
killed (the kernel closes its sockets at once, and its peers drop what it declared).
An operator's own token (``alive_observer``) does not count: ``status`` or ``watch``
on a swarm name is not a swarm.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import zenoh

from uavswarm.common.keys import KeyExprError, Keys

LOG = logging.getLogger("operator")

SETTLE = 0.2
"""Discovery has settled when the peers and routers connected have not changed this long [s]."""
DISCOVERY = 1.0
"""The longest wait for discovery to settle [s]: bounds what the check adds to a start."""
ASK_TIMEOUT = 1.0
"""How long the liveliness get waits for answers [s]; it ends when every one connected has answered."""


class SwarmRunningError(Exception):
    """The swarm to start already answers; its message is the operator's one line."""


@dataclass(frozen=True, slots=True)
class Answered:
    """What of a swarm answered the liveliness get."""

    world: bool
    agents: tuple[int, ...]

    def __bool__(self) -> bool:
        return self.world or bool(self.agents)

    def describe(self) -> str:
        agents = f"agents {', '.join(map(str, self.agents))}" if self.agents else ""
        if self.world and agents:
            return f"its world and {agents}"
        return "its world" if self.world else f"{agents} (no world)"


def _connected(session: zenoh.Session) -> frozenset[str]:
    info = session.info
    return frozenset(str(z) for z in (*info.peers_zid(), *info.routers_zid()))


def settle(session: zenoh.Session, settle_s: float = SETTLE, limit: float = DISCOVERY) -> None:
    """Wait until the peers and routers ``session`` is connected to have not changed for
    ``settle_s`` [s], at most ``limit`` [s]."""
    began = time.monotonic()
    last, since = _connected(session), began
    while (now := time.monotonic()) - since < settle_s and now - began < limit:
        time.sleep(0.02)
        current = _connected(session)
        if current != last:
            last, since = current, time.monotonic()


def answering(session: zenoh.Session, keys: Keys) -> Answered:
    """The world and the agents of ``keys``' swarm whose liveliness tokens answer, once
    discovery has settled (``settle``)."""
    began = time.monotonic()
    settle(session)
    world = False
    agents: set[int] = set()
    for reply in session.liveliness().get(keys.alive_any, timeout=ASK_TIMEOUT):
        sample = reply.ok
        if sample is None:
            continue
        key = str(sample.key_expr)
        if key == keys.alive_world:
            world = True
            continue
        try:
            agents.add(keys.id_in(key, "alive/agent"))
        except KeyExprError:  # an observer's token, or none of the protocol's
            continue
    found = Answered(world=world, agents=tuple(sorted(agents)))
    what = found.describe() if found else "nothing"
    LOG.debug("swarm %s: %s answered in %.3f s", keys.swarm, what, time.monotonic() - began)
    return found


def refuse_running(session: zenoh.Session, keys: Keys) -> None:
    """SwarmRunningError when ``keys``' swarm already answers."""
    found = answering(session, keys)
    if found:
        raise SwarmRunningError(
            f"swarm {keys.swarm} is already running: {found.describe()} answered; "
            "nothing was started (stop it first, or give another --swarm)"
        )
