"""Shutdown safety net of every service."""

from __future__ import annotations


def test_shutdown_watchdog_exits_a_stalled_process() -> None:
    """A clean-up that hangs after a stop request still ends the process (stacks dumped)."""
    import subprocess
    import sys

    code = ("import logging, time\n"
            "import kagami.runtime.service as s\n"
            "s.SHUTDOWN_GRACE_S = 0.5\n"
            "s._shutdown_watchdog(logging.getLogger('t')).start()\n"
            "time.sleep(30)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=20)
    assert out.returncode == 0
    assert "shutdown stalled" in out.stderr and "Thread" in out.stderr
