"""Stand-ins for the few zenoh objects the processes' callbacks touch, for unit tests
that drive those callbacks directly (no network): a sample, its payload, a publisher
that keeps what it was given (and can be waited on), and a session that hands out
such publishers."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh


class FakePublisher:
    def __init__(self) -> None:
        self.payloads: list[bytes] = []
        self._put = threading.Condition()

    def put(self, payload: bytes) -> None:
        with self._put:
            self.payloads.append(payload)
            self._put.notify_all()

    def wait_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Block until ``predicate()`` holds (checked at each put) or ``timeout`` [s]; whether it held."""
        with self._put:
            return self._put.wait_for(predicate, timeout)


class FakeSession:
    def __init__(self) -> None:
        self.publishers: dict[str, FakePublisher] = {}

    def declare_publisher(self, key: str, **_: object) -> FakePublisher:
        return self.publishers.setdefault(key, FakePublisher())


@dataclass
class FakePayload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class FakeSample:
    key_expr: str
    payload: FakePayload
    kind: zenoh.SampleKind = field(default_factory=lambda: zenoh.SampleKind.PUT)
