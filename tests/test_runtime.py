"""Signals: SIGTERM asks a process to stop; SIGQUIT makes it say where every thread is."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

PROGRAM = """
import threading, sys
from uavswarm.common.runtime import install_stop_handlers
stop = threading.Event()
install_stop_handlers(stop)
print("ready", flush=True)
stop.wait(30)
print("stopped" if stop.is_set() else "timed out", flush=True)
"""


def test_sigquit_dumps_tracebacks_and_sigterm_stops() -> None:
    p = subprocess.Popen(
        [sys.executable, "-c", PROGRAM], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        p.send_signal(signal.SIGQUIT)
        time.sleep(0.3)  # faulthandler writes at once; the process must still be running
        assert p.poll() is None
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0
    assert out.strip() == "stopped"
    assert "most recent call first" in err and 'File "<string>", line' in err, err
