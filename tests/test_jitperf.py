"""lab/jitperf.py: the perf map it writes places numba's functions where this process runs
them, under their source names."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from uavswarm.lab.jitperf import elf_functions, readable

# In a process of its own, so that numba loads the engine after the hooks are in place:
# a flight of the compiled engine and one call of the vehicle model from Python, then
# the function holding the model's entry address, as the map places it.
PLACED = """
import json
import numpy as np
import uavswarm.core.jit
from uavswarm.lab import jitperf
objects = jitperf.record()
from uavswarm.core.dynamics import FleetState, QuadrotorModel, advance_fleet
from uavswarm.core.formation import Formation, Shape
from uavswarm.sim.batchsim import BatchSpec, simulate_batch
spec = BatchSpec(agents=4, timeline=((0.0, Formation(Shape.CIRCLE, 0.8, 0.0, altitude=0.8)),), duration=0.2)
engine = simulate_batch(spec).engine
QuadrotorModel().advance(FleetState.landed_at(np.zeros((2, 2))), np.zeros((2, 4)), 0.002)
found = jitperf.functions(objects, jitperf.jit_address)
cres = next(iter(advance_fleet.overloads.values()))
entry = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
holding = [f.name for f in found if f.start <= entry < f.start + f.size]
spans = sorted((f.start, f.start + f.size) for f in found)
overlaps = sum(1 for a, b in zip(spans, spans[1:]) if b[0] < a[1])
names = [f.name for f in found]
print(json.dumps({"engine": engine, "holding": holding, "names": names, "overlaps": overlaps}))
"""


def test_the_map_places_the_vehicle_model_at_its_entry_and_names_the_engine() -> None:
    proc = subprocess.run([sys.executable, "-c", PLACED], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out["engine"] == "compiled"
    assert out["holding"] == ["uavswarm.core.dynamics.advance_fleet"]
    assert out["overlaps"] == 0
    assert any(name.startswith("uavswarm.sim.engineloop.fly") for name in out["names"]), out["names"]


def test_the_command_writes_the_map_perf_reads() -> None:
    args = ["sim", "--agents", "4", "--shape", "circle", "--duration", "0.2", "--json"]
    proc = subprocess.run(
        [sys.executable, "-m", "uavswarm.lab.jitperf", *args], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout)["agents"] == 4
    said = re.search(r"perf map: (/tmp/perf-(\d+)\.map) \((\d+) functions\)", proc.stderr)
    assert said is not None, proc.stderr[-3000:]
    path = Path(said[1])
    try:
        lines = path.read_text().splitlines()
        assert len(lines) == int(said[3]) > 0
        for line in lines:
            start, size, name = line.split(" ", 2)
            assert int(start, 16) > 0 and int(size, 16) > 0 and name
    finally:
        path.unlink(missing_ok=True)


def test_names_are_read_from_numbas_mangling() -> None:
    mangled = "_ZN8uavswarm3sim13enginecontrol11control_runB3v31B42c8tJTIeFIjxE5ArrayIdLi2E"
    assert readable(mangled) == "uavswarm.sim.enginecontrol.control_run"
    assert readable("cfunc." + mangled) == "cfunc.uavswarm.sim.enginecontrol.control_run"
    assert readable("NRT_incref") == "NRT_incref"


def test_what_is_not_an_elf_object_is_refused() -> None:
    with pytest.raises(ValueError, match="not a 64-bit little-endian ELF object"):
        list(elf_functions(b"MZ\x90\x00" + bytes(60)))
