"""Names for numba's compiled code in a `perf` profile of the simulator.

    perf record -F 2000 -o engine.data -- python -m uavswarm.lab.jitperf sim --agents 16 --runs 20 ...
    perf report -i engine.data --no-children --sort sym

numba writes machine code into memory that perf cannot name: a profile of the
compiled engine (sim/engine*.py) shows bare addresses.  perf names such code from
/tmp/perf-<pid>.map, one line per function ("START SIZE NAME", hexadecimal).  This
runs ``operator`` with the arguments given (``sim`` or ``study --jobs 1``: the workers
of a pool write no map) in this process and, at its exit, writes that file for every
function numba compiled or loaded from its cache here, named as the source names it
(``uavswarm.sim.enginecontrol.control_run``).

How: numba keeps each compiled library's object code (ELF) while it loads it into
its JIT; ``record`` keeps a copy (it hooks numba's ``CPUCodeLibrary``, an internal
class: tests/test_jitperf.py says when a numba release moves it).  ``functions`` reads
each object's symbol table, and places each section where numba's JIT puts most of
its exported functions.  A function LLVM inlined into its caller has
no code of its own: its time is its caller's.
"""

from __future__ import annotations

import atexit
import os
import struct
import sys
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

Objects = list[tuple[Any, bytes]]
"""(numba's code library, its object code) as loaded or compiled."""

STT_FUNC = 2
SHT_SYMTAB = 2


class Function(NamedTuple):
    start: int
    """Its address in this process."""
    size: int
    """Bytes of machine code."""
    name: str
    """The source's name of it (``readable``)."""


class Symbol(NamedTuple):
    name: str
    section: int
    value: int
    """Offset in its section."""
    size: int


def elf_functions(elf: bytes) -> Iterator[Symbol]:
    """The function symbols of a 64-bit little-endian ELF object (what LLVM emits here)."""
    if elf[:4] != b"\x7fELF" or elf[4] != 2 or elf[5] != 1:
        raise ValueError("not a 64-bit little-endian ELF object")
    shoff, shentsize, shnum = struct.unpack_from("<Q", elf, 0x28)[0], *struct.unpack_from("<HH", elf, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", elf, shoff + k * shentsize) for k in range(shnum)]
    for _, kind, _, _, offset, size, link, _, _, entsize in sections:
        if kind != SHT_SYMTAB:
            continue
        strings = sections[link][4]
        for at in range(offset, offset + size, entsize):
            name_at, info, _, shndx, value, length = struct.unpack_from("<IBBHQQ", elf, at)
            if info & 0xF != STT_FUNC or shndx == 0 or length == 0:
                continue
            end = elf.index(b"\0", strings + name_at)
            yield Symbol(elf[strings + name_at : end].decode(), shndx, value, length)


def readable(symbol: str) -> str:
    """``_ZN8uavswarm3sim6engine3flyB3v12...`` -> ``uavswarm.sim.engine.fly``: the names of a
    mangled symbol's nested parts, without numba's suffixes (its wrappers keep their
    prefix: ``cpython.``, ``cfunc.``)."""
    prefix, _, rest = symbol.partition("_ZN")
    if not rest:
        return symbol
    parts, i = [], 0
    while i < len(rest) and rest[i].isdigit():
        j = i
        while j < len(rest) and rest[j].isdigit():
            j += 1
        length = int(rest[i:j])
        parts.append(rest[j : j + length])
        i = j + length
    return prefix + ".".join(parts) if parts else symbol


def functions(objects: Objects, address_of: Callable[[Any, str], int]) -> list[Function]:
    """Every function of ``objects`` at its address: ``address_of(library, name)`` is the
    JIT's address of an exported symbol (0 if it has none).  A section is placed where
    most of its exported symbols put it: a name two libraries both define (numba's
    runtime helpers, a kernel linked into both) resolves to one of them only."""
    found: dict[int, Function] = {}
    for library, elf in objects:
        symbols = list(elf_functions(elf))
        votes: dict[int, Counter[int]] = {}
        for s in symbols:
            address = address_of(library, s.name)
            if address:
                votes.setdefault(s.section, Counter())[address - s.value] += 1
        base = {section: counts.most_common(1)[0][0] for section, counts in votes.items()}
        for s in symbols:
            if s.section in base:
                start = base[s.section] + s.value
                found.setdefault(start, Function(start, s.size, readable(s.name)))
    return sorted(found.values())


def jit_address(library: Any, name: str) -> int:
    """numba's JIT address of the exported symbol ``name`` of ``library``; 0 for a local one."""
    return int(library._codegen._engine.get_function_address(name))


def record() -> Objects:
    """From now on keep each library's object code as numba loads it from its cache or
    compiles it; returns the list it fills."""
    from numba.core import codegen

    cls: Any = codegen.CPUCodeLibrary
    objects: Objects = []
    loaded, compiled = cls._set_compiled_object, cls._object_compiled_hook.__func__

    def set_compiled_object(self: Any, value: bytes) -> None:
        objects.append((self, bytes(value)))
        loaded(self, value)

    def object_compiled_hook(owner: Any, module: Any, buf: bytes) -> None:
        compiled(owner, module, buf)
        library = getattr(module, "_CPUCodeLibrary__library", None)
        if library is not None:
            objects.append((library, bytes(buf)))

    cls._set_compiled_object = set_compiled_object
    cls._object_compiled_hook = classmethod(object_compiled_hook)
    return objects


def write_map(found: list[Function], path: Path) -> None:
    path.write_text("".join(f"{f.start:x} {f.size:x} {f.name}\n" for f in found))


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if args else 2
    import uavswarm.core.jit  # noqa: F401  (numba's cache directory, set before numba is imported)

    objects = record()
    path = Path(f"/tmp/perf-{os.getpid()}.map")

    def at_exit() -> None:
        found = functions(objects, jit_address)
        write_map(found, path)
        print(f"perf map: {path} ({len(found)} functions)", file=sys.stderr)

    atexit.register(at_exit)
    from uavswarm.operator.cli import main as operator

    return operator(args)


if __name__ == "__main__":
    sys.exit(main())
