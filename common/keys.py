"""Every zenoh key expression of the protocol, built in this one module.

See docs/protocol.md for who publishes what.  ``<swarm>`` separates swarms on one
network; ids are 1-based integers.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

_SWARM_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class KeyExprError(ValueError):
    """A key that does not belong to the protocol."""


def validate_swarm(name: str) -> str:
    if not _SWARM_RE.match(name):
        raise ValueError(
            f"swarm name {name!r} is invalid: use 1-64 letters, digits, '_', '-' or '.', "
            "starting with a letter or digit"
        )
    return name


def validate_id(agent_id: int) -> int:
    if isinstance(agent_id, bool) or not isinstance(agent_id, int) or agent_id < 1:
        raise ValueError(f"agent id must be a positive integer, got {agent_id!r}")
    return agent_id


@dataclass(frozen=True, slots=True)
class Keys:
    """Key expressions of one swarm."""

    swarm: str

    def __post_init__(self) -> None:
        validate_swarm(self.swarm)

    @property
    def root(self) -> str:
        return f"swarm/{self.swarm}"

    @property
    def all(self) -> str:
        return f"{self.root}/**"

    # Public contract (docs/protocol.md): keep exactly.
    @property
    def truth(self) -> str:
        return f"{self.root}/world/truth"

    def agent_state(self, agent_id: int) -> str:
        return f"{self.root}/agent/{validate_id(agent_id)}/state"

    @property
    def agent_state_any(self) -> str:
        return f"{self.root}/agent/*/state"

    def diagnostics(self, role: str, process_id: int) -> str:
        """Where a process publishes its counts of dropped messages (docs/protocol.md)."""
        if role not in ("agent", "world"):
            raise KeyExprError(f"diagnostics role must be agent or world, got {role!r}")
        return f"{self.root}/diag/{role}/{int(process_id)}"

    @property
    def diagnostics_any(self) -> str:
        return f"{self.root}/diag/*/*"

    @property
    def formation_command(self) -> str:
        return f"{self.root}/command/formation"

    @property
    def fault_command(self) -> str:
        return f"{self.root}/command/fault"

    # World <-> vehicle links (the motion-capture feed and the radio link to the autopilot).
    def vehicle_measured(self, agent_id: int) -> str:
        return f"{self.root}/vehicle/{validate_id(agent_id)}/measured"

    def vehicle_control(self, agent_id: int) -> str:
        return f"{self.root}/vehicle/{validate_id(agent_id)}/control"

    @property
    def vehicle_control_any(self) -> str:
        return f"{self.root}/vehicle/*/control"

    # The radio medium: the world delivers to agent <rx> the states it hears.
    def radio_delivery(self, rx: int) -> str:
        return f"{self.root}/radio/{validate_id(rx)}"

    @property
    def radio_delivery_any(self) -> str:
        return f"{self.root}/radio/*"

    # The benchmark's raw-zenoh baseline (operator bench): stamped states, no world between.
    @property
    def bench_raw(self) -> str:
        return f"{self.root}/bench/raw"

    # The benchmark's skeleton (lab/skeleton.py): this runtime's message pattern, no maths.
    def skeleton_to(self, agent_id: int) -> str:
        return f"{self.root}/bench/skeleton/to/{validate_id(agent_id)}"

    def skeleton_from(self, agent_id: int) -> str:
        return f"{self.root}/bench/skeleton/from/{validate_id(agent_id)}"

    @property
    def skeleton_from_any(self) -> str:
        return f"{self.root}/bench/skeleton/from/*"

    @property
    def skeleton_stop(self) -> str:
        return f"{self.root}/bench/skeleton/stop"

    def skeleton_alive(self, agent_id: int) -> str:
        return f"{self.root}/bench/skeleton/alive/{validate_id(agent_id)}"

    @property
    def skeleton_alive_any(self) -> str:
        return f"{self.root}/bench/skeleton/alive/*"

    # Liveliness tokens.
    def alive_agent(self, agent_id: int) -> str:
        return f"{self.root}/alive/agent/{validate_id(agent_id)}"

    @property
    def alive_agent_any(self) -> str:
        return f"{self.root}/alive/agent/*"

    @property
    def alive_world(self) -> str:
        return f"{self.root}/alive/world"

    def alive_observer(self, tag: str) -> str:
        return f"{self.root}/alive/observer/{tag}"

    @property
    def alive_any(self) -> str:
        return f"{self.root}/alive/**"

    # Parsing.
    def id_in(self, key: str, kind: str) -> int:
        """The id in ``swarm/<s>/<kind>/<id>/...`` (kind: agent, vehicle, alive/agent)."""
        return _id_in(self.root, key, kind)


@functools.lru_cache(maxsize=4096)
def _id_in(root: str, key: str, kind: str) -> int:
    """``Keys.id_in``, remembered: every message's key is parsed, and a swarm's keys are
    few (0.3 us a call remembered, 0.9 us parsed).  A key that does not parse raises
    each time (nothing is remembered of it)."""
    prefix = f"{root}/{kind}/"
    if not key.startswith(prefix):
        raise KeyExprError(f"key {key!r} is not under {prefix!r}")
    head = key[len(prefix) :].split("/", 1)[0]
    if not head.isdigit() or head.startswith("0"):
        raise KeyExprError(f"key {key!r} has no valid id after {prefix!r}")
    return int(head)
