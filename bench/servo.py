"""Servo loop timing with the sim running: period jitter, compute time per tick, missed deadlines.

Starts the real sim and servo processes on a private loopback Zenoh bus, streams a sinusoidal
joint reference at 200 Hz (the retarget role), and reads the servo's own loop statistics from
ServoStatus (a sliding window of 2000 ticks, sampled every few seconds). Also reports the tracking
error the servo sees and any mode change (a false contact would show here).

    .venv/bin/python bench/servo.py [--seconds 30]

Last line: ``BENCH servo jitter_ms_p99=… missed=… compute_ms_p50=…``.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from kagami.protocol import JointReference, ServoCommand, ServoStatus
from kagami.servo.robot import ServoRobot

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.harness import ServiceProcess, TestBus  # noqa: E402
PROFILE = "talos"


def stream(bus: TestBus, robot: ServoRobot, stop: threading.Event) -> None:
    names = list(robot.names)
    pub = bus.publisher("retarget/reference", JointReference)
    pub.wait_matched(10)
    q0 = robot.q_reference
    i = names.index("arm_left_4_joint")
    t0 = time.monotonic()
    k = 0
    while not stop.is_set():
        t = time.monotonic() - t0
        q, qd, qdd = q0.copy(), np.zeros(len(names)), np.zeros(len(names))
        q[i] += 0.3 * np.sin(np.pi * t)
        qd[i] = 0.3 * np.pi * np.cos(np.pi * t)
        qdd[i] = -0.3 * np.pi**2 * np.sin(np.pi * t)
        pub.put(JointReference(header=pub.header(), names=names, q=q.tolist(), qd=qd.tolist(), qdd=qdd.tolist()))
        k += 1
        time.sleep(max(0.0, t0 + k * 0.005 - time.monotonic()))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=30.0, help="measured duration [default: 30]")
    parser.add_argument("--warmup", type=float, default=3.0, help="seconds before measuring [default: 3]")
    args = parser.parse_args(argv)
    robot = ServoRobot.load(PROFILE)
    bus = TestBus(robot="bench")  # a key namespace of its own; the profile is named explicitly
    stop = threading.Event()
    procs: list[ServiceProcess] = []
    try:
        procs.append(ServiceProcess(bus, "sim", ["--profile", PROFILE]).wait_alive(60))
        status = bus.collect("servo/status", ServoStatus)
        procs.append(ServiceProcess(bus, "servo", ["--profile", PROFILE]).wait_alive(60))
        threading.Thread(target=stream, args=(bus, robot, stop), daemon=True).start()
        status.wait_for(lambda m: m.mode == "tracking", 30)
        cmd = bus.publisher("servo/command", ServoCommand)
        cmd.wait_matched(10)
        halts: list[str] = []

        def resume_on_halt(m: ServoStatus) -> None:
            """A stalled reference stream (loaded machine) halts the servo: count it and resume."""
            if m.mode == "halted" and (not halts or halts[-1] != f"{m.header.seq}"):
                halts.append(f"{m.header.seq}")
                cmd.put(ServoCommand(header=cmd.header(), action="resume", reason="bench"))
        bus.node.subscribe("servo/status", ServoStatus, resume_on_halt)
        time.sleep(args.warmup)
        base = status.messages[-1].loop
        n0 = len(status.messages)
        windows = []
        end = time.monotonic() + args.seconds
        while time.monotonic() < end:
            time.sleep(min(8.0, max(0.1, end - time.monotonic())))
            windows.append(status.messages[-1].loop)
        window = status.messages[n0:]
        last = window[-1].loop
        assert base is not None and last is not None
        ticks = last.ticks - base.ticks
        missed = last.missed - base.missed
        jit50 = float(np.median([w.jitter_ms_p50 for w in windows]))
        jit99 = float(np.max([w.jitter_ms_p99 for w in windows]))
        comp50 = float(np.median([w.compute_ms_p50 for w in windows]))
        comp99 = float(np.max([w.compute_ms_p99 for w in windows]))
        errs = np.array([m.tracking_error_max for m in window if m.mode == "tracking"])
        modes = sorted({m.mode for m in window})
        load = os.getloadavg()[0]
        print(f"servo loop over {args.seconds:.0f} s with the sim running (load average {load:.1f}, "
              f"{os.cpu_count()} cores)")
        print(f"  ticks {ticks}  missed deadlines {missed}  rate {ticks / args.seconds:.1f} Hz")
        print(f"  period jitter  p50 {jit50:.3f} ms   p99 {jit99:.3f} ms (worst window)")
        print(f"  compute/tick   p50 {comp50:.3f} ms   p99 {comp99:.3f} ms (worst window)")
        if len(errs):
            print(f"  tracking error (0.3 rad, 0.5 Hz elbow sine)  p50 {np.percentile(errs, 50):.4f} rad   "
                  f"p95 {np.percentile(errs, 95):.4f} rad")
        halted = sum(1 for a, b in zip(window, window[1:]) if b.mode == "halted" and a.mode != "halted")
        print(f"  modes seen: {', '.join(modes)}; halts (stale reference, resumed by the bench): {halted}")
        print(f"BENCH servo jitter_ms_p99={jit99:.3f} missed={missed} compute_ms_p50={comp50:.3f} "
              f"jitter_ms_p50={jit50:.3f} compute_ms_p99={comp99:.3f} ticks={ticks} halts={halted} load={load:.1f}")
        return 0
    finally:
        stop.set()
        for p in reversed(procs):
            p.stop()
        bus.close()


if __name__ == "__main__":
    sys.exit(main())
