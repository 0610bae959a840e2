"""The protocol codec fuzzed: every decoder, on arbitrary bytes and on arbitrary msgpack
near the messages' shapes, refuses what it cannot decode with a MessageError and
never fails otherwise (a process never dies of a message)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavswarm.common import messages as msg

from .test_messages import DECODERS

msgpack_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**64 - 1)
    | st.floats()
    | st.text(max_size=8)
    | st.binary(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=6)
    ),
    max_leaves=20,
)
near_valid = st.fixed_dictionaries(
    {},
    optional={
        k: msgpack_values
        for k in (
            "id",
            "t",
            "pos",
            "vel",
            "phase",
            "mode",
            "epoch",
            "ref",
            "formation",
            "neighbours",
            "euler",
            "status",
            "u",
            "vehicles",
            "links",
            "shape",
            "radius",
            "alpha",
            "target",
            "altitude",
        )
    },
)


@pytest.mark.parametrize("decode", DECODERS)
@settings(max_examples=150, deadline=None)
@given(data=st.binary(max_size=256))
def test_decoders_on_arbitrary_bytes(decode: Callable[[bytes], object], data: bytes) -> None:
    with contextlib.suppress(msg.MessageError):
        decode(data)


@pytest.mark.parametrize("decode", DECODERS)
@settings(max_examples=150, deadline=None)
@given(value=st.one_of(msgpack_values, near_valid))
def test_decoders_on_arbitrary_msgpack(decode: Callable[[bytes], object], value: object) -> None:
    with contextlib.suppress(msg.MessageError):
        decode(msgpack.packb(value))
