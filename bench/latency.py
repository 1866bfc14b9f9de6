"""End-to-end latency of the pipeline with the whole stack running, per hop and end to end.

Starts sim, servo, retarget, sync and perception (synthetic operator) as real processes on an
isolated Zenoh bus on loopback, listens for ``--seconds`` and matches messages by the origin
trace every header carries: keypoint published -> first task frame derived from it -> first joint
reference -> first joint command. Monotonic stamps are comparable because every process runs on
this host. Also reports the stream rates seen on the bus and the CPU use of each service.

    .venv/bin/python bench/latency.py [--seconds 20]

Last line: ``BENCH latency e2e_ms_p50=... e2e_ms_p99=...``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from kagami.protocol import (BodyKeypoints, HeadPose, JointCommand, JointReference, JointState, ServiceHealth,
                             TaskFrame)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.harness import TestBus, measure_window, running_stack  # noqa: E402

STACK: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("sim", ()), ("servo", ()), ("retarget", ()), ("sync", ()), ("perception", ("--body", "synthetic")),
)
HOPS = (("keypoints -> task frame", "kp", "frame"), ("task frame -> joint reference", "frame", "ref"),
        ("joint reference -> joint command", "ref", "cmd"), ("end to end", "kp", "cmd"))
EXPECTED_HZ = {"human/keypoints": 14.0, "human/head": 20.0, "sync/frame": 200.0, "retarget/reference": 200.0,
               "robot/command": 200.0, "robot/state": 200.0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0, help="measurement window")
    args = parser.parse_args()

    bus = TestBus()
    first: dict[str, dict[tuple[str, int], int]] = {k: {} for k in ("kp", "frame", "ref", "cmd")}
    counts: dict[str, int] = defaultdict(int)
    lock = threading.Lock()
    measuring = threading.Event()

    def on(kind: str, suffix: str):  # noqa: ANN202
        def handler(msg) -> None:  # noqa: ANN001
            if not measuring.is_set():
                return
            with lock:
                counts[suffix] += 1
                if kind == "kp":
                    first["kp"][(msg.header.source, msg.header.seq)] = msg.header.stamp_ns
                elif kind and msg.header.origin is not None:
                    o = msg.header.origin
                    first[kind].setdefault((o.source, o.seq), msg.header.stamp_ns)
        return handler

    bus.node.subscribe("human/keypoints", BodyKeypoints, on("kp", "human/keypoints"))
    bus.node.subscribe("human/head", HeadPose, on("", "human/head"))
    bus.node.subscribe("sync/frame", TaskFrame, on("frame", "sync/frame"))
    bus.node.subscribe("retarget/reference", JointReference, on("ref", "retarget/reference"))
    bus.node.subscribe("robot/command", JointCommand, on("cmd", "robot/command"))
    bus.node.subscribe("robot/state", JointState, on("", "robot/state"))
    servo_health: list[ServiceHealth] = []
    bus.node.subscribe("health/servo", ServiceHealth, servo_health.append)

    try:
        with running_stack(bus, STACK) as procs:
            time.sleep(3.0)  # links up, servo in tracking, FIFOs primed
            fifo0 = dict(servo_health[-1].counters) if servo_health else {}
            elapsed, cpu = measure_window(procs, args.seconds, measuring)
            fifo1 = dict(servo_health[-1].counters) if servo_health else {}
    finally:
        bus.close()

    with lock:
        kp = first["kp"]
        results: dict[str, np.ndarray] = {}
        for label, a, b in HOPS:
            src = first[a]
            dst = first[b]
            d = [(dst[k] - src[k]) / 1e6 for k in dst if k in src]
            results[label] = np.asarray(d)
    print(f"{'hop':<34} {'n':>6} {'p50 ms':>8} {'p95 ms':>8} {'p99 ms':>8}")
    for label, _, _ in HOPS:
        d = results[label]
        if d.size == 0:
            print(f"{label:<34} {0:>6} {'-':>8} {'-':>8} {'-':>8}")
            continue
        p50, p95, p99 = np.percentile(d, [50, 95, 99])
        print(f"{label:<34} {d.size:>6} {p50:>8.2f} {p95:>8.2f} {p99:>8.2f}")
    print()
    print(f"{'stream':<22} {'rate Hz':>8} {'expected':>9}")
    for suffix, hz in EXPECTED_HZ.items():
        print(f"{suffix:<22} {counts[suffix] / elapsed:>8.1f} {hz:>9.1f}")
    print()
    print("CPU use per service (% of one core): " + ", ".join(f"{k} {v:.0f}" for k, v in cpu.items()))
    fifo = {k: fifo1[k] - fifo0.get(k, 0) for k in fifo1 if k.startswith("fifo_")}
    print("servo reference FIFO during the window (the latency/smoothness trade-off): "
          + (", ".join(f"{k[5:]} {v}" for k, v in fifo.items()) or "no servo health seen"))
    print("note: these are pipeline latencies (a keypoint's first effect on a command). The robot's motion "
          "also trails the operator's by sync's interpolation delay (--delay-s, default 0.1 s: keypoints "
          "arrive every 71 ms at 14 Hz, so frames are interpolated between two samples rather than extrapolated).")
    e2e = results["end to end"]
    if e2e.size == 0:
        print(f"no joint command traced back to a keypoint ({len(kp)} keypoints seen)", file=sys.stderr)
        print("BENCH latency e2e_ms_p50=nan e2e_ms_p99=nan n=0")
        return 1
    p50, p99 = np.percentile(e2e, [50, 99])
    print(f"BENCH latency e2e_ms_p50={p50:.2f} e2e_ms_p99={p99:.2f} n={e2e.size} "
          f"keypoints_hz={counts['human/keypoints'] / elapsed:.1f} command_hz={counts['robot/command'] / elapsed:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
