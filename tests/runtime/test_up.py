"""kagami up: the supervisor restarts crashed services with backoff, retires misconfigured ones,
and the whole command stops cleanly on SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from kagami.cli.up import Child, Supervisor, service_command, stack_children
from support.harness import free_port


def _run_until(sup: Supervisor, pred, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not pred():
        sup.poll()
        time.sleep(0.05)


def test_crash_is_restarted_with_growing_backoff() -> None:
    crash = Child("crasher", [sys.executable, "-c", "import sys; sys.exit(1)"])
    sup = Supervisor([crash])
    _run_until(sup, lambda: crash.restarts >= 2)
    assert crash.restarts >= 2 and not crash.retired
    assert crash.backoff >= 4.0  # 1 s, then 2 s, then 4 s
    sup.shutdown()


def test_usage_errors_are_not_restarted() -> None:
    bad = Child("bad", [sys.executable, "-c", "import sys; sys.exit(2)"])
    sup = Supervisor([bad])
    _run_until(sup, lambda: bad.retired)
    assert bad.retired == "configuration error" and bad.restarts == 0


def test_service_command_is_an_isolated_mesh() -> None:
    cmd = service_command("sync", 20000, ["--robot", "g1"])
    assert cmd[1:3] == ["-m", "kagami.sync"]
    assert cmd[cmd.index("--listen") + 1] == "tcp/127.0.0.1:20002"
    connect = cmd[cmd.index("--connect") + 1].split(",")
    assert "tcp/127.0.0.1:20002" not in connect and "tcp/127.0.0.1:20000" in connect


def test_body_spec_goes_to_perception_only() -> None:
    children = stack_children(["perception", "sync"], 20000, ["--robot", "g1"], body="depth:sim:synthetic:wave")
    perception, sync = (c.cmd for c in children)
    assert perception[perception.index("--body") + 1] == "depth:sim:synthetic:wave"
    assert perception[perception.index("--robot") + 1] == "g1" and "--body" not in sync
    assert "--body" not in stack_children(["perception"], 20000, [])[0].cmd


def test_up_stops_cleanly_on_sigint() -> None:
    base = free_port() // 10 * 10 % 50000 + 10000
    proc = subprocess.Popen([sys.executable, "-m", "kagami.cli", "up", "--base-port", str(base)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        time.sleep(8)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    assert "stopped" in out
    assert "Traceback" not in out
    assert "embedded loopback stack is OPEN: no authentication" in out, "kagami up must say it is open"


def test_children_die_with_a_killed_supervisor() -> None:
    """kagami up killed with SIGKILL (no chance to clean up) leaves no service behind."""
    base = free_port() // 10 * 10 % 50000 + 10000
    proc = subprocess.Popen([sys.executable, "-m", "kagami.cli", "up", "--only", "speech", "--base-port", str(base)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    child = None
    try:
        deadline = time.monotonic() + 60
        while child is None and time.monotonic() < deadline:
            out = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
            child = int(out[0]) if out else None
            time.sleep(0.1)
        assert child is not None, "no child process started"
        proc.kill()
        proc.wait(10)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                os.kill(child, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
        else:
            os.kill(child, signal.SIGKILL)
            raise AssertionError("the speech service outlived its killed supervisor")
    finally:
        if proc.poll() is None:
            proc.kill()
