"""The key expressions of the public contract (common/keys.py), and the swarm names refused."""

from __future__ import annotations

import pytest

from uavswarm.common.keys import KeyExprError, Keys, validate_swarm


def test_keys_are_the_public_contract() -> None:
    k = Keys("lab")
    assert k.truth == "swarm/lab/world/truth"
    assert k.agent_state(3) == "swarm/lab/agent/3/state"
    assert k.formation_command == "swarm/lab/command/formation"
    assert k.id_in("swarm/lab/agent/12/state", "agent") == 12
    assert k.radio_delivery(2) == "swarm/lab/radio/2"
    for bad in ("swarm/lab/agent/x/state", "swarm/lab/agent/01/state", "swarm/other/agent/1/state"):
        with pytest.raises(KeyExprError):
            k.id_in(bad, "agent")
    with pytest.raises(ValueError, match="positive integer"):
        k.agent_state(0)


@pytest.mark.parametrize("name", ["", "a/b", "a*", "$x", "x" * 65, "-lead"])
def test_swarm_names_rejected(name: str) -> None:
    with pytest.raises(ValueError, match="swarm name"):
        validate_swarm(name)
