"""favour_process lowers the niceness of every thread of its process where permitted, and says so;
without the permission it changes nothing (run in a child process: the test's own stays as it is)."""

from __future__ import annotations

import subprocess
import sys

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
