"""Stream rates of the whole stack over a minute, as the paper states them (Sec. II): body
keypoints ~14 Hz, head pan/tilt ~20 Hz, task frames, joint references, joint commands and robot
states at the 200 Hz servo rate; with the CPU use of every service.

Rates are measured from the publishers' own monotonic stamps (``header.stamp_ns``) of the messages
seen on a real Zenoh bus, so transport delays do not enter; the longest gap between consecutive
stamps shows stalls. The table is written to ``artifacts/rates.md``.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import numpy as np
import pytest

from kagami.protocol import BodyKeypoints, HeadPose, JointCommand, JointReference, JointState, TaskFrame
from support.harness import CpuMeter

pytestmark = [pytest.mark.slow]

WINDOW_S = 60.0
STREAMS: dict[str, tuple[type, float, float, float]] = {
    # key: (message, paper rate Hz, lowest and highest accepted fraction of it)
    "human/keypoints": (BodyKeypoints, 14.0, 0.95, 1.05),
    "human/head": (HeadPose, 20.0, 0.95, 1.05),
    "sync/frame": (TaskFrame, 200.0, 0.85, 1.02),
    "retarget/reference": (JointReference, 200.0, 0.80, 1.02),
    "robot/command": (JointCommand, 200.0, 0.85, 1.02),
    "robot/state": (JointState, 200.0, 0.85, 1.02),
}
"""Never faster than the paper's rate (a loop on absolute deadlines cannot gain ticks). Slower only
within what a loaded shared 2-core machine costs: a 200 Hz loop that misses a deadline skips the
tick rather than bursting, and retarget supersedes frames it cannot keep up with (counted). On a
quiet machine every stream is within 1 % (see the issue notes); at load 9 the 200 Hz streams fell
to 173-193 Hz while the 14 and 20 Hz streams held."""
STACK = (("sim", ()), ("servo", ()), ("retarget", ()), ("sync", ()),
         ("perception", ("--body", "synthetic", "--head", "synthetic")), ("speech", ()))


def test_stream_rates_over_a_minute(bus, start_service, artifacts_dir):
    stamps: dict[str, list[int]] = defaultdict(list)
    lock = threading.Lock()
    measuring = threading.Event()

    def recorder(key: str):  # noqa: ANN202
        def on(msg) -> None:  # noqa: ANN001
            if measuring.is_set():
                with lock:
                    stamps[key].append(msg.header.stamp_ns)
        return on

    for key, (msg_type, *_) in STREAMS.items():
        bus.node.subscribe(key, msg_type, recorder(key))
    procs = [start_service(name, *args, timeout=90) for name, args in STACK]
    time.sleep(3.0)  # links up, FIFOs primed
    meter = CpuMeter(procs)
    t0 = time.monotonic()
    measuring.set()
    time.sleep(WINDOW_S)
    measuring.clear()
    elapsed = time.monotonic() - t0
    cpu = meter.percent()
    for p in procs:
        assert p.proc.poll() is None, f"{p.service} exited during the run:\n{p.output()[-3000:]}"

    rows, failures = [], []
    for key, (_, hz, low, high) in STREAMS.items():
        with lock:
            s = np.sort(np.array(stamps[key], dtype=np.int64))
        assert len(s) > 10, f"{key}: only {len(s)} messages in {elapsed:.0f} s"
        rate = (len(s) - 1) / ((s[-1] - s[0]) * 1e-9)
        gap_ms = float(np.max(np.diff(s))) / 1e6
        rows.append(f"| `{key}` | {hz:g} | {rate:.2f} | {len(s)} | {gap_ms:.1f} |")
        if not low * hz <= rate <= high * hz:
            failures.append(f"{key}: {rate:.2f} Hz, outside [{low * hz:g}, {high * hz:g}] (paper {hz:g} Hz)")
    table = "\n".join([f"Stream rates over {elapsed:.0f} s (publisher stamps)", "",
                       "| key | paper Hz | measured Hz | messages | longest gap ms |", "|---|---|---|---|---|",
                       *rows, "", "CPU use per service (% of one core): "
                       + ", ".join(f"{k} {v:.0f}" for k, v in cpu.items()), ""])
    (artifacts_dir / "rates.md").write_text(table)
    print(table)
    assert not failures, "\n".join(failures) + "\n\n" + table
    for name, pct in cpu.items():
        assert pct < 90.0, f"{name} used {pct:.0f} % of a core: it cannot keep its rate with any load\n{table}"
