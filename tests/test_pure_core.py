"""The control mathematics, the dynamics and the radio model import without zenoh,
and the core, the controller, the world's simulation and the simulator without the
wire codec: they own their types, common/messages.py maps them to the wire.

The core's types are msgspec Structs (a fast frozen record), so msgspec itself may be
imported; what may not is the project's codec (common/messages.py, common/wire.py),
msgpack, and any use of msgspec's encoders and decoders in those modules' sources."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PURE = [
    "uavswarm.core.constants",
    "uavswarm.core.formation",
    "uavswarm.core.laws",
    "uavswarm.core.position_control",
    "uavswarm.core.repulsion",
    "uavswarm.core.dynamics",
    "uavswarm.core.radio",
    "uavswarm.core.metrics",
    "uavswarm.core.types",
    "uavswarm.common.messages",
    "uavswarm.agent.controller",
    "uavswarm.world.sim",
    "uavswarm.sim.closedloop",
    "uavswarm.core.timelines",
    "uavswarm.operator.verdict",
]

BLOCKER = """
import sys
BLOCKED = {BLOCKED!r}
class Block:
    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") for b in BLOCKED):
            raise ImportError(name + " is blocked in this test")
        return None
sys.meta_path.insert(0, Block())
import importlib
for mod in sys.argv[1:]:
    importlib.import_module(mod)
assert not BLOCKED & set(sys.modules)
print("ok")
"""

NO_ZENOH = BLOCKER.format(BLOCKED={"zenoh"})
NO_WIRE = BLOCKER.format(BLOCKED={"zenoh", "msgpack", "uavswarm.common.messages", "uavswarm.common.wire"})
CODECS = (
    "msgspec.msgpack",
    "msgspec.json",
    "msgspec.yaml",
    "msgspec.toml",
    "msgspec.convert",
    "msgspec.to_builtins",
)


def _modules(*paths: str) -> list[str]:
    """Module names of the files ``paths`` (globs relative to the repository root)."""
    files = sorted(f for p in paths for f in ROOT.glob(p))
    return ["uavswarm." + ".".join(f.relative_to(ROOT).with_suffix("").parts) for f in files]


CODEC_FREE = _modules("core/*.py", "sim/*.py", "agent/controller.py", "world/sim.py", "world/medium.py")


def test_pure_modules_import_without_zenoh() -> None:
    out = subprocess.run([sys.executable, "-c", NO_ZENOH, *PURE], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_core_imports_without_the_wire_codec() -> None:
    assert "uavswarm.core.types" in CODEC_FREE and "uavswarm.sim.closedloop" in CODEC_FREE
    out = subprocess.run([sys.executable, "-c", NO_WIRE, *CODEC_FREE], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_core_sources_use_no_encoder_or_decoder() -> None:
    """msgspec gives the core its record type, not an encoding: the wire's layout is
    common/wire.py's alone."""
    sources = {m: (ROOT / Path(*m.split(".")[1:])).with_suffix(".py").read_text() for m in CODEC_FREE}
    assert "class AgentState(msgspec.Struct" in sources["uavswarm.core.types"]
    used = {m: [c for c in CODECS if c in text] for m, text in sources.items()}
    assert not {m: c for m, c in used.items() if c}


def test_blocker_really_blocks() -> None:
    out = subprocess.run(
        [sys.executable, "-c", NO_ZENOH, "uavswarm.common.session"], capture_output=True, text=True
    )
    assert out.returncode != 0
    assert "zenoh is blocked" in out.stderr
    out = subprocess.run(
        [sys.executable, "-c", NO_WIRE, "uavswarm.common.messages"], capture_output=True, text=True
    )
    assert out.returncode != 0
    assert "is blocked" in out.stderr


NO_NUMBA = BLOCKER.format(BLOCKED={"numba", "llvmlite"})
OPERATOR = [
    "uavswarm.operator.cli",
    "uavswarm.operator.commands",
    "uavswarm.operator.up",
    "uavswarm.world.layout",
]


def test_the_operator_imports_no_compiler_but_for_sim_and_study() -> None:
    """numba alone is most of a second of start-up: ``operator status`` and the others
    must not pay it (``main`` imports the simulator for ``sim`` and ``study`` only)."""
    out = subprocess.run([sys.executable, "-c", NO_NUMBA, *OPERATOR], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    out = subprocess.run(
        [sys.executable, "-c", NO_NUMBA, "uavswarm.world.sim"], capture_output=True, text=True
    )
    assert out.returncode != 0 and "numba is blocked" in out.stderr  # the world's physics does
