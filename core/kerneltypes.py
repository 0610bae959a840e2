"""What the scalar kernels take for a run of floats: a list in the agent, a 1-D float64
numpy array in the compiled simulator; the kernels only index it."""

from __future__ import annotations

from typing import Protocol


class Floats(Protocol):
    """Indexable floats (a list, a tuple, a 1-D float64 array)."""

    def __getitem__(self, index: int, /) -> float: ...


class MutableFloats(Floats, Protocol):
    """Floats a kernel writes to (its scratch)."""

    def __setitem__(self, index: int, value: float, /) -> None: ...
