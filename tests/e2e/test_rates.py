"""The whole stack's streams over a minute (Sec. II: body keypoints ~14 Hz, head pan/tilt ~20 Hz,
task frames, joint references, joint commands and robot states at the 200 Hz servo rate), measured
by ``bench/rates.py`` (publisher stamps of the messages seen on a real Zenoh bus; the table goes to
``artifacts/rates.md``).

Asserted is the behaviour, which holds on a loaded machine: every stream flows, in order, without a
stall that would halt the servo for a long time, never faster than its rate (the loops run on
absolute deadlines and skip a missed tick rather than burst), every service below a core. How close
each rate comes to the paper's is the benchmark's number, not a test's: a 2.0 GHz 2-core machine
running the suite measured 114-168 Hz on the 200 Hz streams (issue 14), a quiet one within 1 %.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from support.harness import REPO_ROOT

pytestmark = [pytest.mark.slow]

WINDOW_S = 60.0
STREAMS = ("human/keypoints", "human/head", "sync/frame", "retarget/reference", "robot/command", "robot/state")
FLOWS = 0.2
"""A stream flows: at least this fraction of its rate over the minute (a stopped or stuck stream
publishes nothing; a loaded machine costs the 200 Hz streams up to about half their ticks)."""
NEVER_FASTER = 1.02
"""Never faster than the rate (stamps jitter a little)."""
MAX_GAP_MS = 2000.0
"""No stall longer than this in any stream (a loaded machine stalls a process for a few hundred ms)."""
CPU_MAX_PCT = 100.0
"""Every service below one core: one that needs a whole core cannot keep its rate under any load."""


def _bench(seconds: float, table: str) -> tuple[dict[str, str], str]:
    out = subprocess.run([sys.executable, str(REPO_ROOT / "bench" / "rates.py"), "--seconds", str(seconds),
                          "--table", table], capture_output=True, text=True, timeout=seconds + 240)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    line = next(x for x in out.stdout.splitlines() if x.startswith("BENCH rates "))
    return dict(kv.split("=", 1) for kv in line.split()[2:]), out.stdout


def test_stream_rates_over_a_minute(artifacts_dir):
    v, report = _bench(WINDOW_S, str(artifacts_dir / "rates.md"))
    print(report)
    assert v["exited"] == "none", f"{v['exited']} exited during the run\n{report}"
    for s in STREAMS:
        k = s.replace("/", "_")
        fraction, gap, disorder = float(v[f"{k}_fraction"]), float(v[f"{k}_gap_ms"]), int(v[f"{k}_disorder"])
        assert fraction >= FLOWS, f"{s} does not flow: {fraction:.2f} of its rate\n{report}"
        assert fraction <= NEVER_FASTER, f"{s} faster than its rate ({fraction:.3f}): a loop bursts\n{report}"
        assert disorder == 0, f"{s}: {disorder} messages out of stamp order\n{report}"
        assert gap <= MAX_GAP_MS, f"{s} stalled {gap:.0f} ms\n{report}"
    for key, pct in v.items():
        if key.startswith("cpu_"):
            assert float(pct) < CPU_MAX_PCT, f"{key[4:-4]} used {float(pct):.0f} % of a core\n{report}"
