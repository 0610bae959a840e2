"""Real time: which measurement each vehicle's newest control answers, pure.

An agent's control carries the time ``t`` of the measurement it was computed from
(docs/protocol.md). The world notes it as each control comes (``answered``) and,
at each measurement it publishes (``published``), counts the period just flown,
per flying vehicle: *fresh* if its control answered the measurement at the
period's start, *late* if only the one before (a control one period old, as an
agent's clock out of phase with the world's gives now and then in real time),
*stale* if older (its agent answers later than that, or not at all).

Before it flies the next period the world waits, bounded, for the answers it is
missing (world/realtime.py): the answers to the measurement before the newest,
from the vehicles whose agents answered the one before that (``missing``). So no
vehicle flies a period on a control more than a period old (late, never stale),
whether the world keeps real time or not, while the agents compute their answers
to the newest measurement as the world flies; where the answers come late, the
world runs slower than real time instead; and an agent gone silent (killed,
frozen, landed) holds the world once, for the bound, and not again until it
answers. It also times each answer's round trip, from the measurement's put to the
control taken: the world waits for the answers to the measurement before the newest,
so real time holds while the slowest round trip is within two periods, and beyond
that the world's period is half of it. The clock is passed in; world/node.py is the
adapter.
"""

from __future__ import annotations

import math
from collections.abc import Collection

from uavswarm.common.diagnostics import AnswerStats
from uavswarm.common.runtime import LatencyMeter

NEVER = -math.inf


class Answers:
    def __init__(self) -> None:
        self._answered: dict[int, float] = {}
        """Per vehicle, the time of the newest measurement its control answered [s]."""
        self._published = (NEVER, NEVER, NEVER)
        """The times of the three newest measurements published, oldest first [s]."""
        self._put_at = (NEVER, NEVER, NEVER)
        """When those went out [s, wall]; NEVER where not told."""
        self._fresh = self._late = self._stale = self._waits = self._gave_up = 0
        self._waited = 0.0
        self._trips = LatencyMeter()
        self._slowest: tuple[float, int] | None = None
        """The window's longest round trip [s] and its vehicle."""

    def answered(self, vid: int, t: float, wall: float | None = None) -> None:
        """Vehicle ``vid``'s control, computed from its measurement of time ``t`` [s], came
        (taken at ``wall`` [s, wall], which times its round trip). A ``t`` later than the
        newest measurement published answers none (an agent of an earlier world, or a bad
        message): it is not noted, or it would count every later period fresh and the
        vehicle never waited for."""
        if self._published[2] >= t > self._answered.get(vid, NEVER):
            self._answered[vid] = t
            if wall is not None:
                self._time_trip(vid, t, wall)

    def _time_trip(self, vid: int, t: float, wall: float) -> None:
        """The round trip of ``vid``'s answer to the measurement of ``t``, one of the three
        newest published with its wall time."""
        for sent, put_at in zip(self._published, self._put_at, strict=True):
            if sent == t and put_at > NEVER:
                trip = wall - put_at
                self._trips.add([trip])
                if self._slowest is None or trip > self._slowest[0]:
                    self._slowest = (trip, vid)
                return

    def published(self, t: float, flying: Collection[int], wall: float | None = None) -> None:
        """The measurements of time ``t`` [s] go out (at ``wall`` [s, wall], from which
        their answers' round trips are timed); ``flying``: the vehicles that flew the
        period before them under their agents' control."""
        _, before, start = self._published
        if start > NEVER:
            for vid in flying:
                answered = self._answered.get(vid, NEVER)
                if answered >= start:
                    self._fresh += 1
                elif answered >= before > NEVER:
                    self._late += 1
                else:
                    self._stale += 1
        self._published = (before, start, t)
        _, put_before, put_start = self._put_at
        self._put_at = (put_before, put_start, NEVER if wall is None else wall)

    def missing(self, flying: Collection[int]) -> set[int]:
        """Of ``flying``, the vehicles whose agents answered the measurement two before
        the newest but not yet the one before the newest: the answers to wait for."""
        older, before, _ = self._published
        answered = self._answered
        return {v for v in flying if v in answered and older <= answered[v] < before}

    def waited(self, seconds: float, *, gave_up: bool) -> None:
        """A wait for answers of ``seconds`` [s], which ended at its bound if ``gave_up``."""
        self._waits += 1
        self._waited += seconds
        self._gave_up += gave_up

    def window(self) -> AnswerStats:
        """The counts and round trips since the last call, reset."""
        slowest, self._slowest = self._slowest, None
        stats = AnswerStats(
            self._fresh,
            self._late,
            self._stale,
            self._waits,
            self._waited,
            self._gave_up,
            round_trip=self._trips.window(),
            slowest=None if slowest is None else slowest[1],
        )
        self._fresh = self._late = self._stale = self._waits = self._gave_up = 0
        self._waited = 0.0
        return stats
