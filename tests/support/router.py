"""The Kagami router (``python -m kagami.runtime.router``) as a real process of a test."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence


class RouterProcess:
    """``python -m kagami.runtime.router`` with its output in a temporary file; always reaped."""

    def __init__(self, *args: str, prefix: Sequence[str] = ()) -> None:
        """``prefix``: a command that runs the router elsewhere (``ip netns exec NS``: another host)."""
        self.args = args
        self.prefix = tuple(prefix)
        self._log = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen([*prefix, sys.executable, "-m", "kagami.runtime.router", *args], stdout=self._log,
                                     stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                                     start_new_session=True)

    def output(self) -> str:
        self._log.flush()
        self._log.seek(0)
        return self._log.read()

    def wait_output(self, text: str, timeout: float = 30.0) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            out = self.output()
            if text in out:
                return out
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"router never printed {text!r} (exit code {self.proc.poll()}); output:\n{self.output()}")

    def kill(self) -> None:
        """SIGKILL (a crashed router) and reap."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(5)

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        return self.proc.returncode
