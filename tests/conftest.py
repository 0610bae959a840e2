"""Settings for the whole suite."""

import signal
import threading
from collections.abc import Iterator

import pytest
from hypothesis import settings

# Tests assert outcomes, never wall-clock speed: the unit tests run on the CPU the
# real-time system tests leave idle (tests/lanes.sh), where one example can wait for
# a core far longer than hypothesis's default 200 ms deadline.
settings.register_profile("suite", deadline=None)
settings.load_profile("suite")

# The longest system tests first (measured in the lockstep lane on two cores, 20-70 s
# each), so that pytest-xdist's workers, fed one test at a time (tests/lanes.sh), end
# together instead of one waiting on the other's last long test. Order only.
LONGEST_FIRST = (
    "tests/system/test_paper_scenario.py::test_up_runs_paper_scenario_2[N6]",
    "tests/system/test_mcap.py",
    "tests/system/test_netns.py::test_scenario_2_across_namespaces[via-router]",
    "tests/system/test_plugin_law.py",
    "tests/system/test_faults.py::test_paper_scenario_1",
    "tests/system/test_paper_scenario.py",
    "tests/system/test_netns.py::test_scenario_2_across_namespaces",
    "tests/system/test_vehicles.py",
    "tests/system/test_faults.py",
    "tests/system/test_operator_cli.py",
)


def _rank(item: pytest.Item) -> int:
    return next(
        (k for k, prefix in enumerate(LONGEST_FIRST) if item.nodeid.startswith(prefix)), len(LONGEST_FIRST)
    )


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    items.sort(key=_rank)  # stable: the rest keep their order


_HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


@pytest.fixture(autouse=True)
def _signal_handlers_restored() -> Iterator[None]:
    """Each test leaves the signal handlers of the tests' process as it found them. A
    program's ``main`` called in the process (``uav-router``'s, say) installs its stop
    handlers there, and the processes a later test starts would inherit what they left:
    a handled SIGINT reaches a child at its default, an ignored one stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {s: signal.getsignal(s) for s in _HANDLED}
    yield
    for s, handler in before.items():
        if handler is not None and signal.getsignal(s) is not handler:
            signal.signal(s, handler)
