"""Real-time scheduling of the control path (``--rt-priority``): who runs under SCHED_FIFO,
the refusals, and how ``operator up`` and the benchmark pass it to the processes."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable

import pytest

from uavswarm.agent import cli as agent_cli
from uavswarm.common.runtime import RealtimeError, RealtimePriority, run_batched, run_when_idle
from uavswarm.operator.launcher import tuning_args
from uavswarm.world import cli as world_cli


def fifo_allowed() -> bool:
    try:
        RealtimePriority(5).check()
    except RealtimeError:
        return False
    return True


def test_priorities_out_of_range_are_refused() -> None:
    for bad in (0, 100, -3):
        with pytest.raises(ValueError, match=r"\[1, 99\]"):
            RealtimePriority(bad)
    with pytest.raises(ValueError, match=r"\[2, 99\]"):
        tuning_args("period", 1)


def test_none_changes_nothing() -> None:
    before = os.sched_getscheduler(0)
    rt = RealtimePriority(None)
    rt.check()
    rt.enter()
    assert os.sched_getscheduler(0) == before


def test_check_leaves_the_callers_policy_and_enter_raises_only_the_calling_thread() -> None:
    """The caller keeps its policy (time-shared, or idle when the suite runs under
    ``chrt --idle``); only the thread that calls ``enter`` becomes SCHED_FIFO."""
    if not fifo_allowed():
        # Not root / no CAP_SYS_NICE: the refusal must say why.
        with pytest.raises(RealtimeError, match="CAP_SYS_NICE"):
            RealtimePriority(20).check()
        return
    before = os.sched_getscheduler(0)
    assert before != os.SCHED_FIFO
    rt = RealtimePriority(20)
    rt.check()
    assert os.sched_getscheduler(0) == before
    seen: list[tuple[int, int]] = []

    def worker() -> None:
        rt.enter()
        rt.enter()  # once per thread; the second call is a no-op
        seen.append((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [(os.SCHED_FIFO, 20)]
    assert os.sched_getscheduler(0) == before  # this thread untouched


def test_check_puts_back_a_policy_the_caller_already_had() -> None:
    """A process started under ``chrt -f 7`` stays there; check only tries."""
    if not fifo_allowed():
        pytest.skip("SCHED_FIFO is not allowed here")
    seen: list[tuple[int, int]] = []

    def started_under_chrt() -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(7))
        RealtimePriority(20).check()
        seen.append((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))

    t = threading.Thread(target=started_under_chrt)
    t.start()
    t.join()
    assert seen == [(os.SCHED_FIFO, 7)]


def test_agents_run_one_above_the_world() -> None:
    world, agent = tuning_args("period", 20)
    assert world == ["--radio-delivery", "period", "--rt-priority", "19"]
    assert agent == ["--rt-priority", "20"]
    assert tuning_args() == (["--radio-delivery", "period"], [])


@pytest.mark.parametrize(
    ("main", "argv"), [(agent_cli.main, ["--id", "1"]), (world_cli.main, ["--agents", "2"])]
)
def test_clis_refuse_a_bad_priority_with_a_message(
    main: Callable[[list[str]], int], argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--rt-priority", "0"])
    assert exc.value.code == 2
    assert "real-time priority must be in [1, 99], got 0" in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="no SCHED_IDLE on this system")
def test_run_when_idle_lowers_only_the_calling_thread() -> None:
    before = os.sched_getscheduler(0)
    seen: list[tuple[bool, int]] = []

    def worker() -> None:
        seen.append((run_when_idle(), os.sched_getscheduler(0)))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [(True, os.SCHED_IDLE)]
    assert os.sched_getscheduler(0) == before


@pytest.mark.skipif(not hasattr(os, "SCHED_BATCH"), reason="no SCHED_BATCH on this system")
def test_run_batched_covers_the_threads_started_after_it_and_no_other() -> None:
    """The agent calls it before its zenoh session opens: zenoh's threads, started then, are
    batched too; a thread that was running already keeps its policy."""
    before = os.sched_getscheduler(0)
    seen: list[object] = []

    def child() -> None:
        seen.append(os.sched_getscheduler(0))

    def worker() -> None:
        seen.append(run_batched())
        seen.append(os.sched_getscheduler(0))
        t = threading.Thread(target=child)
        t.start()
        t.join()

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [True, os.SCHED_BATCH, os.SCHED_BATCH]
    assert os.sched_getscheduler(0) == before
