"""False contacts and state gaps of the servo with the whole stack running on a loaded machine.

Starts sim, servo, retarget, sync and perception (synthetic operator, one gesture) as real
processes on an isolated Zenoh bus, adds ``--busy`` CPU busy loops (``while 1: pass``), and for
``--seconds`` counts the share of time the servo is tracking, the contacts it raises (its own ``contacts`` counter: with nobody
pushing, every one is false unless the robot really touches something), the peak observer
residual it reports, its late-state holds, and the gaps of the sim's state stream (measurement
times ``sample_ns``, and publish stamps).

    .venv/bin/python bench/servo_load.py [--seconds 30] [--busy 2] [--gesture raise_both]

Last line: ``BENCH servo_load contacts=... residual_max_Nm=... state_gap_ms_p999=... ...``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from kagami.protocol import JointState, ServiceHealth, ServoStatus

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.harness import TestBus, running_stack  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=30.0, help="measurement window")
    parser.add_argument("--busy", type=int, default=2, help="CPU busy loops started for the window")
    parser.add_argument("--gesture", default="raise_both", help="synthetic operator gesture ('' cycles all)")
    args = parser.parse_args()

    bus = TestBus()
    lock = threading.Lock()
    measuring = threading.Event()
    stamps: list[tuple[int, int | None]] = []
    residuals: list[float] = []
    tracking: list[bool] = []
    modes: list[tuple[str, str]] = []
    health: list[dict[str, int]] = []

    def on_state(m: JointState) -> None:
        if measuring.is_set():
            with lock:
                stamps.append((m.header.stamp_ns, m.sample_ns))

    def on_status(m: ServoStatus) -> None:
        if measuring.is_set():
            with lock:
                residuals.append(m.residual)
                tracking.append(m.mode == "tracking")
                if not modes or modes[-1] != (m.mode, m.reason):
                    modes.append((m.mode, m.reason))

    def on_health(m: ServiceHealth) -> None:
        with lock:
            health.append(dict(m.counters) | {"_measuring": int(measuring.is_set())})

    bus.node.subscribe("robot/state", JointState, on_state)
    bus.node.subscribe("servo/status", ServoStatus, on_status)
    bus.node.subscribe("health/servo", ServiceHealth, on_health)
    gesture = ("--gesture", args.gesture) if args.gesture else ()
    stack = (("sim", ()), ("servo", ("--ref-timeout-s", "0.5")), ("retarget", ()), ("sync", ()),
             ("perception", ("--body", "synthetic", *gesture)))
    busy: list[subprocess.Popen] = []
    try:
        with running_stack(bus, stack):
            time.sleep(4.0)  # tracking, the operator's posture reached
            with lock:
                c0 = health[-1] if health else {}
            busy = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(args.busy)]
            measuring.set()
            time.sleep(args.seconds)
            measuring.clear()
            time.sleep(1.2)  # the next health report
    finally:
        for b in busy:
            b.kill()
            b.wait()
        bus.close()

    with lock:
        c1 = health[-1] if health else {}
        st = np.array([s for s, _ in stamps], dtype=np.int64)
        sa = np.array([s if s is not None else 0 for _, s in stamps], dtype=np.int64)
    d = {k: c1.get(k, 0) - c0.get(k, 0) for k in ("contacts", "state_late_holds", "observer_resets", "stop_masked",
                                                   "ref_acc_bounded", "mode_changes")}
    gaps = np.diff(sa) / 1e6 if sa.size > 1 and sa.all() else np.diff(st) / 1e6
    lag = (st - sa) / 1e6 if sa.all() else np.zeros(1)
    p999, gmax = (float(np.percentile(gaps, 99.9)), float(gaps.max())) if gaps.size else (float("nan"),) * 2
    print(f"modes seen: {modes}")
    print(f"servo counters over the window: {d}")
    print(f"state gaps (measurement times) ms: p50 {np.percentile(gaps, 50):.1f} p99 {np.percentile(gaps, 99):.1f} "
          f"p99.9 {p999:.1f} max {gmax:.1f}; publish stamp after measurement ms: p99 "
          f"{np.percentile(lag, 99):.1f} max {lag.max():.1f}")
    rmax = max(residuals) if residuals else float("nan")
    tracking_pct = 100.0 * float(np.mean(tracking)) if tracking else 0.0
    print(f"BENCH servo_load contacts={d['contacts']} residual_max_Nm={rmax:.1f} state_gap_ms_p999={p999:.0f} "
          f"state_gap_ms_max={gmax:.0f} late_holds={d['state_late_holds']} tracking_pct={tracking_pct:.0f} busy={args.busy} "
          f"gesture={args.gesture or 'all'} seconds={args.seconds:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
