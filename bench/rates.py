"""Stream rates of the whole stack, against the paper's (Sec. II), with the CPU use of every service.

Starts sim, servo, retarget, sync, perception (synthetic body and head) and speech as real
processes on an isolated Zenoh bus on loopback and records, for ``--seconds``, the publishers' own
monotonic stamps (``header.stamp_ns``) of every message seen on the bus, so transport delays do
not enter. Per stream: the rate, its fraction of the paper's rate (the protocol's ``TOPICS``
table: body keypoints ~14 Hz, head pose ~20 Hz, task frames, joint references, joint commands and
robot states at the 200 Hz servo rate), the longest gap between consecutive stamps (stalls) and
how many messages arrived out of stamp order. Prints a Markdown table (also written to
``--table``) and one line:

    .venv/bin/python bench/rates.py [--seconds 30] [--table artifacts/rates.md]

``BENCH rates robot_state_hz=... robot_state_fraction=... robot_state_gap_ms=... robot_state_disorder=...
(every stream) cpu_sim_pct=... (every service) min_fraction=... exited=... seconds=...``

On a quiet machine every stream is within 1 % of the paper's rate; at load average 9 on a shared
2-core machine the 200 Hz streams fell to 173-193 Hz while the 14 and 20 Hz streams held; on a
2.0 GHz 2-core Xeon running the whole test suite, 114-168 Hz (issue 14). The loops run on absolute
deadlines and skip a missed tick rather than burst, so a stream is never faster than its rate.
``tests/e2e/test_rates.py`` runs this benchmark and asserts the behaviour only (every stream
flows, in order, without long stalls; every service below a core).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from kagami.protocol import TOPICS
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.harness import TestBus, measure_window, running_stack  # noqa: E402

STREAMS = ("human/keypoints", "human/head", "sync/frame", "retarget/reference", "robot/command", "robot/state")
STACK: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("sim", ()), ("servo", ()), ("retarget", ()), ("sync", ()),
    ("perception", ("--body", "synthetic", "--head", "synthetic")), ("speech", ()),
)
WARMUP_S = 3.0
"""Links up, FIFOs primed, before the window."""


def paper_hz(suffix: str) -> float:
    """The rate the protocol's topic table gives (``"~14 Hz"``, ``"200 Hz"``)."""
    topic = next(t for t in TOPICS if t.suffix == suffix)
    return float(topic.rate.strip("~ ").split()[0])


def name(suffix: str) -> str:
    return suffix.replace("/", "_")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=30.0, help="measurement window")
    parser.add_argument("--table", default="", help="also write the Markdown table to this file")
    args = parser.parse_args()

    bus = TestBus()
    stamps: dict[str, list[int]] = defaultdict(list)
    lock = threading.Lock()
    measuring = threading.Event()

    def recorder(suffix: str):  # noqa: ANN202
        def on(msg) -> None:  # noqa: ANN001
            if measuring.is_set():
                with lock:
                    stamps[suffix].append(msg.header.stamp_ns)
        return on

    for suffix in STREAMS:
        bus.node.subscribe(suffix, next(t.message for t in TOPICS if t.suffix == suffix), recorder(suffix))
    try:
        with running_stack(bus, STACK) as procs:
            time.sleep(WARMUP_S)
            elapsed, cpu = measure_window(procs, args.seconds, measuring)
            exited = [p.service for p in procs if p.proc.poll() is not None]
    finally:
        bus.close()

    values: dict[str, float] = {}
    rows = []
    for suffix in STREAMS:
        with lock:
            arrived = np.array(stamps[suffix], dtype=np.int64)
        s = np.sort(arrived)
        hz = paper_hz(suffix)
        rate = (len(s) - 1) / ((s[-1] - s[0]) * 1e-9) if len(s) > 1 else 0.0
        gap_ms = float(np.max(np.diff(s))) / 1e6 if len(s) > 1 else float("inf")
        disorder = int(np.sum(np.diff(arrived) <= 0)) if len(arrived) > 1 else 0
        values.update({f"{name(suffix)}_hz": rate, f"{name(suffix)}_fraction": rate / hz,
                       f"{name(suffix)}_gap_ms": gap_ms, f"{name(suffix)}_disorder": disorder,
                       f"{name(suffix)}_messages": len(s)})
        rows.append(f"| `{suffix}` | {hz:g} | {rate:.2f} | {len(s)} | {gap_ms:.1f} | {disorder} |")
    values.update({f"cpu_{k}_pct": v for k, v in cpu.items()})
    table = "\n".join([f"Stream rates over {elapsed:.0f} s (publisher stamps)", "",
                       "| key | paper Hz | measured Hz | messages | longest gap ms | out of order |",
                       "|---|---|---|---|---|---|", *rows, "", "CPU use per service (% of one core): "
                       + ", ".join(f"{k} {v:.0f}" for k, v in cpu.items()), ""])
    print(table)
    if args.table:
        Path(args.table).parent.mkdir(parents=True, exist_ok=True)
        Path(args.table).write_text(table)
    min_fraction = min(values[f"{name(s)}_fraction"] for s in STREAMS)
    fields = " ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items())
    print(f"BENCH rates {fields} min_fraction={min_fraction:.3f} exited={','.join(exited) or 'none'} "
          f"seconds={elapsed:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
