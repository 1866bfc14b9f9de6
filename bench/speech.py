"""Parse time per utterance of the speech grammar (paper Section V).

Runs the pure parser (tokenize, match every rule, build, reject with suggestions) over accepted
and rejected utterances, in context, and prints percentiles. Last line:
``BENCH speech parse_us_p50=... parse_us_p99=... reject_us_p50=... n=...``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from kagami.speech.context import Context
from kagami.speech.grammar import load_grammar
from kagami.speech.parser import parse

ACCEPTED = [
    "move right hand forward", "move the left hand up 5 centimetres", "right hand back a little",
    "open left hand", "close both hands", "stop", "resume", "emergency stop", "again", "more",
    "move right hand up twenty five millimetres", "raise the left hand two and a half inches",
    "robot, could you move the left hand back 1 cm, please?", "move it down a bit", "3 cm more",
    "let go of the left hand", "move left hand away from me 4 cm", "reset",
]
REJECTED = ["fly to the moon", "move right hand up 5", "move both hands up", "move hand up",
            "up right move hand", "please stop moving the left hand"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=5.0, help="measuring time per group")
    args = ap.parse_args()
    g = load_grammar()

    def measure(texts: list[str]) -> np.ndarray:
        samples: list[float] = []
        ctx = Context()
        end = time.perf_counter() + args.seconds
        while time.perf_counter() < end:
            for t in texts:
                t0 = time.perf_counter_ns()
                ctx = parse(t, g, ctx).context
                samples.append((time.perf_counter_ns() - t0) / 1e3)
        return np.asarray(samples)

    measure(ACCEPTED[:3])  # warm up
    acc, rej = measure(ACCEPTED), measure(REJECTED)
    for name, s in (("accepted", acc), ("rejected", rej)):
        p = np.percentile(s, [50, 90, 99])
        print(f"{name:9s} n={len(s):7d}  p50={p[0]:8.1f} us  p90={p[1]:8.1f} us  p99={p[2]:8.1f} us  max={s.max():8.1f} us")
    both = np.concatenate([acc, rej])
    print(f"BENCH speech parse_us_p50={np.percentile(both, 50):.1f} parse_us_p99={np.percentile(both, 99):.1f} "
          f"accept_us_p50={np.percentile(acc, 50):.1f} reject_us_p50={np.percentile(rej, 50):.1f} n={len(both)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
