"""``uav-agent``'s program: the agent's compiled build selected (agent/native.py), then the
agent (agent/cli.py).  ``python -m uavswarm.agent.start`` is the same program."""

from __future__ import annotations

import sys

from uavswarm.agent import native


def main(argv: list[str] | None = None) -> int:
    chosen = native.select()
    from uavswarm.agent import cli  # after the selection: it imports the compiled modules

    return cli.main(argv, step=chosen)


if __name__ == "__main__":
    sys.exit(main())
