"""Soak: the whole stack with the synthetic operator cycling through its gestures for ``--minutes``
(issue 18), watching memory and every health counter.

Starts sim, servo, retarget, sync and perception (``--body synthetic``: idle, wave, reach, raise,
point, clap, in turn) as real processes on an isolated Zenoh bus on loopback. Every ``--sample-s``
it reads each service's resident set (``VmRSS``, /proc); the last ``ServiceHealth`` of each is kept.

* ``rss_growth_pct_<service>``: RSS at the end against RSS after the warm-up (the first 20 % of the
  run, at most 60 s: allocators and caches filled), %; ``rss_growth_pct_max`` the largest (target
  ≤ 10 % over 10 minutes).
* ``crashes``: services that exited; ``resumes``: the times the servo left tracking (halted,
  floating or estopped: a starved stream on a loaded machine) and this bench, as the operator,
  resumed it; ``health_not_ok``: health messages after the warm-up whose state was not ``ok``;
  ``cmd_jump_rad_max``: the largest per-tick command step of the whole run.
* ``<service>.<counter>``: every counter of every service's last health message (``:`` and ``/``
  in counter names written ``.``).

    .venv/bin/python bench/soak.py [--minutes 10] [--sample-s 10]

``--minutes`` may be fractional (``0.5`` for a smoke run). Last line: ``BENCH soak minutes=...
rss_growth_pct_max=... crashes=... resumes=... health_not_ok=... cmd_jump_rad_max=...
rss_growth_pct_<service>=... rss_mb_<service>=... <service>.<counter>=...``.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
import time
from pathlib import Path

from kagami.protocol import JointCommand, ServiceHealth, ServoCommand, ServoStatus

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.commands import max_step  # noqa: E402
from support.harness import TestBus, running_stack  # noqa: E402

STACK: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("sim", ()), ("servo", ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")), ("retarget", ()), ("sync", ()),
    ("perception", ("--body", "synthetic")),
)
"""The servo with the fault tests' timeouts: a soak on a busy 2-core machine starves streams now and then."""


def rss_kb(pid: int) -> int:
    """Resident set size of a process, kB (``VmRSS`` of /proc/PID/status; 0 when it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except FileNotFoundError:
        pass
    return 0


def key(text: str) -> str:
    """A counter name as a BENCH key (no ``:`` or ``/``)."""
    return text.replace(":", ".").replace("/", ".")


class Commands:
    """The largest per-tick command step, folded in chunks (a 10-minute run is 120 000 commands)."""

    def __init__(self, bus: TestBus) -> None:
        self.col = bus.collect("robot/command", JointCommand)
        self.jump = 0.0

    def fold(self) -> None:
        cmds = list(self.col.messages)
        self.col.clear()
        self.jump = max(self.jump, max_step(cmds))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0, help="soak duration (fractional allowed)")
    parser.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling period, s")
    args = parser.parse_args()
    duration = args.minutes * 60.0
    warmup = min(60.0, 0.2 * duration)

    bus = TestBus()
    health: dict[str, ServiceHealth] = {}
    not_ok = [0]
    measuring = [False]

    def on_health(m: ServiceHealth) -> None:
        health[m.service] = m
        if measuring[0] and m.state != "ok":
            not_ok[0] += 1
    bus.node.subscribe("health/*", ServiceHealth, on_health)
    status = bus.collect("servo/status", ServoStatus)
    pub = bus.publisher("servo/command", ServoCommand)
    commands = Commands(bus)
    resumes = 0
    left: Counter[str] = Counter()
    try:
        with running_stack(bus, STACK, timeout=180) as procs:
            assert pub.wait_matched(30)
            t_start = time.monotonic()
            base: dict[str, int] = {}
            samples: dict[str, list[int]] = {p.service: [] for p in procs}
            next_sample = t_start
            while (now := time.monotonic()) < t_start + duration:
                last = status.messages[-1] if status.messages else None
                if last is not None and last.mode != "tracking":
                    if last.mode == "estop":
                        pub.put(ServoCommand(header=pub.header(), action="reset", reason="soak"))
                    pub.put(ServoCommand(header=pub.header(), action="resume", reason="soak"))
                    resumes += 1
                    left[f"{last.mode}: {last.reason.split(' (')[0]}"] += 1
                    status.clear()
                    time.sleep(2.0)  # the resume takes effect (and its blend) before looking again
                    continue
                status.clear()
                if not base and now - t_start >= warmup:
                    base = {p.service: rss_kb(p.proc.pid) for p in procs}
                    measuring[0] = True
                if now >= next_sample:
                    for p in procs:
                        samples[p.service].append(rss_kb(p.proc.pid))
                    next_sample += args.sample_s
                commands.fold()
                time.sleep(0.5)
            end = {p.service: rss_kb(p.proc.pid) for p in procs}
            crashes = sum(p.proc.poll() is not None for p in procs)
            commands.fold()
            final_health = dict(health)
            for p in procs:
                print(f"{p.service}: RSS MB every {args.sample_s:g} s "
                      f"{[round(kb / 1024) for kb in samples[p.service]]}", flush=True)
    finally:
        bus.close()

    print(f"the servo left tracking {resumes} times: {dict(left)}")
    growth = {s: (end[s] - base[s]) / base[s] * 100 if base.get(s) else float("nan") for s in end}
    worst = max(growth, key=lambda s: growth[s])
    print(f"RSS growth after the {warmup:.0f} s warm-up: " + ", ".join(f"{s} {g:+.1f} %" for s, g in growth.items()))
    parts = [f"minutes={args.minutes:g}", f"rss_growth_pct_max={growth[worst]:.1f}", f"rss_growth_worst={worst}",
             f"crashes={crashes}", f"resumes={resumes}", f"health_not_ok={not_ok[0]}",
             f"cmd_jump_rad_max={commands.jump:.4f}"]
    parts += [f"rss_growth_pct_{s}={g:.1f}" for s, g in growth.items()]
    parts += [f"rss_mb_{s}={end[s] / 1024:.0f}" for s in end]
    for service, m in sorted(final_health.items()):
        if service.startswith("test"):
            continue
        print(f"{service} ({m.state}) counters: {m.counters}")
        parts += [f"{service}.{key(c)}={v}" for c, v in sorted(m.counters.items())]
    print("BENCH soak " + " ".join(parts))
    return 0 if crashes == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
