"""The world's real-time clock: the physics at a fixed step, caught up to the monotonic
clock, the measurements and ground truth at their rates, the radio's delayed
deliveries when due.

A world starved of CPU drops the backlog beyond ``max_catch_up`` and runs slower
than real time, rather than integrating a long stretch on controls held from before
it; and before each period it waits, bounded, for the answers to the measurement
before that have not come (world/answers.py), rather than fly on controls several
periods old: at real time as behind it, for an answer is late when the agents or the
router are short of a core as much as when the world is. Where every answer comes
within its period nothing is waited for; where one does not, the world runs slower
than real time, at the pace of the slowest answer. The loop runs inside the world
process's adapter (world/node.py) and publishes through it.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uavswarm.world.node import WorldNode

LOG = logging.getLogger("uav-world")

ANSWER_POLL = 0.0005
"""Waiting for answers: how often the controls are taken [s, wall]."""


def run_realtime(node: WorldNode, stop: threading.Event) -> None:
    w = node.world
    dt = w.dt
    measure_every = max(1, round(w.config.physics_rate / node.options.measure_rate))
    truth_every = max(1, round(w.config.physics_rate / node.options.truth_rate))
    per_period = node.options.per_period
    start = time.monotonic()
    steps = 0
    dropped = 0.0
    busy = 0.0
    """Time spent stepping and publishing in the current measurement period [s]."""
    while not stop.is_set():
        now = time.monotonic()
        due = int((now - start - dropped) / dt)
        if due - steps > node.options.max_catch_up / dt:
            dropped += (due - steps) * dt - node.options.max_catch_up
            due = int((now - start - dropped) / dt)
        while steps < due:
            busy_from = time.monotonic()
            if steps % measure_every == 0:
                node.meter.start(busy_from)
                busy = 0.0
            node.take_controls()
            # The steps up to the next measurement or truth, or to the end of the backlog.
            k = min(due - steps, measure_every - steps % measure_every, truth_every - steps % truth_every)
            node.advance(k)
            steps += k
            if steps % truth_every == 0:
                node.publish_truth()
            if steps % measure_every == 0:
                if per_period:
                    node.publish_period(None, time.monotonic())
                else:
                    node.publish_measurements(None)
                flying = note_published(node)
                node.meter.worked(busy + time.monotonic() - busy_from)
                # The next period is flown on controls at most a period old: the answers
                # to the measurement before, missing, waited for (bounded). Behind real
                # time the next period is due already; at real time the wait is on its
                # time, which the loop then catches up on if the answers come soon enough.
                await_answers(node, flying, stop)
            else:
                busy += time.monotonic() - busy_from
        if not per_period and node.medium.next_due() is not None:
            node.flush_delayed(now)
        node.diagnostics(now)
        next_due = start + dropped + (steps + 1) * dt
        stop.wait(max(0.0, next_due - time.monotonic()))
    if dropped > 0.0:
        LOG.warning("fell behind real time: dropped %.3f s of simulation", dropped)


def note_published(node: WorldNode) -> list[int]:
    """The measurements of now went out (``Answers.published``); the vehicles flying."""
    t, flying = node.flying_now()
    node.answers.published(t, flying, time.monotonic())
    return flying


def await_answers(node: WorldNode, flying: list[int], stop: threading.Event) -> None:
    """The controls taken as they come until none of the answers of ``flying`` to the
    measurement before the newest is missing (``Answers.missing``), or for the world's
    ``answer_wait``; nothing when none is missing."""
    bound = node.options.answer_wait
    if bound <= 0.0:
        return
    node.take_controls()
    missing = node.answers.missing(flying)
    if not missing:
        return
    start = now = time.monotonic()
    deadline = start + bound
    while missing and now < deadline and not stop.is_set():
        stop.wait(ANSWER_POLL)
        node.take_controls()
        missing = node.answers.missing(flying)
        now = time.monotonic()
    node.answers.waited(now - start, gave_up=bool(missing))
