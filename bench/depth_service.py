"""The depth body stream as a service: the perception process running the simulated ToF camera and
the Section III detector (``--body depth:sim:synthetic:wave``) on a real Zenoh bus.

Usage: ``.venv/bin/python bench/depth_service.py [--seconds S] [--camera-hz H] [--detect-hz D]``.
Measures, over a window of ``S`` seconds (default 15) once the stream runs: the rate of
``human/keypoints``, the latency from each depth frame's stamp (``header.origin.stamp_ns``, the
camera thread's clock) to the keypoints' arrival here (same host, monotonic clock), the share of
camera frames the detector dropped (newest frame wins), and the process's CPU use (% of one core).
Last line: ``BENCH depth-service keypoints_hz=… latency_ms_p50=… latency_ms_p95=… dropped_pct=… cpu_pct=…``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

from kagami.protocol import BodyKeypoints, ServiceHealth

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.harness import TestBus, measure_window, running_stack  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=15.0, help="measuring window [15]")
    ap.add_argument("--camera-hz", type=float, default=15.0, help="simulated camera rate [15]")
    ap.add_argument("--detect-hz", type=float, default=14.0, help="detector loop rate (--body-rate-hz) [14]")
    args = ap.parse_args()
    bus = TestBus()
    measuring = threading.Event()
    latency_ms: list[float] = []
    count = [0]

    def on_keypoints(m: BodyKeypoints) -> None:
        if measuring.is_set() and m.header.origin is not None:
            latency_ms.append((time.monotonic_ns() - m.header.origin.stamp_ns) / 1e6)
            count[0] += 1

    bus.node.subscribe("human/keypoints", BodyKeypoints, on_keypoints)
    health = bus.collect("health/perception", ServiceHealth)
    stack = [("perception", ["--body", "depth:sim:synthetic:wave", "--head", "none", "--depth-sim-rate-hz",
                             str(args.camera_hz), "--body-rate-hz", str(args.detect_hz)])]
    try:
        with running_stack(bus, stack) as procs:
            health.wait_for(lambda h: h.counters.get("depth_frames_detected", 0) >= 5, timeout=60)
            h0 = health.messages[-1].counters
            window, cpu = measure_window(procs, args.seconds, measuring)
            t_end = time.monotonic_ns()
            h1 = health.wait_for(lambda h: h.header.stamp_ns > t_end, timeout=5).counters
    finally:
        bus.close()
    received = h1["depth_frames_received"] - h0["depth_frames_received"]
    dropped = h1["depth_frames_dropped"] - h0["depth_frames_dropped"]
    rate = count[0] / window
    p50, p95 = (float(np.percentile(latency_ms, q)) for q in (50, 95))
    print(f"camera {args.camera_hz:g} Hz, detector loop {args.detect_hz:g} Hz, {window:.1f} s: {count[0]} keypoint "
          f"messages, {received} camera frames, {dropped} dropped, no person {h1['depth_no_person']}, "
          f"missing keypoints {h1['depth_keypoints_missing']}")
    print(f"BENCH depth-service keypoints_hz={rate:.1f} latency_ms_p50={p50:.1f} latency_ms_p95={p95:.1f} "
          f"dropped_pct={100.0 * dropped / max(received, 1):.1f} cpu_pct={cpu['perception']:.0f}")


if __name__ == "__main__":
    main()
