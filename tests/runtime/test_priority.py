"""favour_process lowers the niceness of every thread of its process where permitted, and says so;
realtime_process puts them under SCHED_FIFO where permitted; without the permission neither changes
anything (run in a child process: the test's own stays as it is)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from kagami.runtime.priority import realtime_process

CHILD = """
import os, threading, time
from kagami.runtime.priority import favour_process
stop = threading.Event()
t = threading.Thread(target=stop.wait); t.start()  # a thread started before (as Zenoh's are)
before = os.getpriority(os.PRIO_PROCESS, t.native_id)
said = favour_process(3)
later = threading.Thread(target=lambda: print(os.getpriority(os.PRIO_PROCESS, 0))); later.start(); later.join()
print(before, os.getpriority(os.PRIO_PROCESS, t.native_id), os.getpriority(os.PRIO_PROCESS, 0))
print(said)
stop.set(); t.join()
"""


def test_favour_process_lowers_every_threads_niceness_or_says_why_not():
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    later, nums, said = out.stdout.strip().splitlines()
    before, thread_after, main_after = map(int, nums.split())
    if said.startswith("niceness lowered"):
        assert thread_after == main_after == int(later) == max(-20, before - 3), out.stdout
    else:
        assert "not permitted" in said and thread_after == main_after == before, out.stdout


RT_CHILD = """
import os, threading
from kagami.runtime.priority import realtime_process
stop = threading.Event()
t = threading.Thread(target=stop.wait); t.start()  # a thread started before (as Zenoh's are)
said = realtime_process(5)
later = threading.Thread(target=lambda: print(os.sched_getscheduler(0))); later.start(); later.join()
print(os.sched_getscheduler(t.native_id), os.sched_getscheduler(0), os.SCHED_FIFO)
print(said)
stop.set(); t.join()
"""


def test_realtime_process_puts_every_thread_under_sched_fifo_or_returns_none():
    assert realtime_process(0) is None  # off
    with pytest.raises(ValueError, match="1-99"):
        realtime_process(100)
    out = subprocess.run([sys.executable, "-c", RT_CHILD], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    later, nums, said = out.stdout.strip().splitlines()
    thread_policy, main_policy, fifo = map(int, nums.split())
    if said != "None":
        assert said.startswith("SCHED_FIFO priority 5")
        assert thread_policy == main_policy == int(later) == fifo, out.stdout
    else:  # not permitted here: nothing changed
        assert thread_policy == main_policy == int(later) != fifo, out.stdout
