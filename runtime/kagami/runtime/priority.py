"""Favour a service's process in the scheduler, where permitted (issue 14).

The sim and the servo run the 200 Hz loops the robot's safety depends on; on a busy machine every
runnable process competes for the same cores, and a descheduled loop misses its deadlines by
hundreds of milliseconds (measured on a 2-core machine with CPU hogs: servo ticks 0.88 s apart).
:func:`favour_process` lowers the niceness of every thread of this process by ``steps`` (relative:
under ``nice -n 10`` the loops run at 0, the rest of the stack at 10), so they win the CPU from
equally-niced work. Linux keeps a niceness per thread: every existing thread (Zenoh's included) is
changed, and threads started later inherit it from the main thread. Without the permission (a
normal user without ``CAP_SYS_NICE``, a container without it) nothing changes and the service runs
as before; the result says what happened.
"""

from __future__ import annotations

import os
from pathlib import Path

LOOP_NICE_STEPS = 10
"""How much more favoured than the rest of the stack the sim's and servo's processes are."""


def _threads() -> list[int]:
    tasks = Path("/proc/self/task")
    if tasks.is_dir():
        return sorted(int(p.name) for p in tasks.iterdir() if p.name.isdigit())
    return [os.getpid()]


def favour_process(steps: int = LOOP_NICE_STEPS) -> str:
    """Lower every thread's niceness by ``steps`` (never below -20); a one-line account."""
    if not hasattr(os, "setpriority"):
        return "process priority unchanged (no setpriority on this platform)"
    changed, refused = 0, 0
    for tid in _threads():
        try:
            nice = os.getpriority(os.PRIO_PROCESS, tid)
            os.setpriority(os.PRIO_PROCESS, tid, max(-20, nice - steps))
            changed += 1
        except PermissionError:
            refused += 1
        except (ProcessLookupError, OSError):  # a thread that ended meanwhile
            continue
    if refused and not changed:
        return f"process priority unchanged (not permitted: needs CAP_SYS_NICE to lower niceness by {steps})"
    return f"niceness lowered by {steps} on {changed} threads (now {os.getpriority(os.PRIO_PROCESS, 0)})"


def realtime_process(priority: int) -> str | None:
    """Put every thread of this process under ``SCHED_FIFO`` at ``priority`` (1-99), where permitted
    (root, ``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO`` allowance); threads started later inherit it.
    A real-time thread runs before every normal one however loaded the machine is (the kernel's
    real-time throttling still leaves normal work 5 % of each second), so the servo's e-stop
    callback and loop are not queued behind busy processes. None when not permitted (or not
    Linux, or ``priority`` 0): the caller falls back to :func:`favour_process`."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return None
    if not 1 <= priority <= 99:
        raise ValueError(f"real-time priority {priority} outside 1-99")
    param = os.sched_param(priority)
    changed = 0
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            changed += 1
        except PermissionError:
            return None if not changed else f"SCHED_FIFO {priority} on {changed} threads (others refused)"
        except (ProcessLookupError, OSError):
            continue
    return f"SCHED_FIFO priority {priority} on {changed} threads" if changed else None
