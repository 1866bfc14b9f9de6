"""What authentication, access control and mutual TLS cost and whether they hold: two real router
processes on loopback, one open (``tcp/``, no credentials) and one secure (``--credentials``, mutual
TLS, the ACL generated from the key table).

- **unauthorized_accepted** (``support.trust_probe``, shared with ``bench/faults.py``): every
  principal of ``kagami.protocol.keys.PRINCIPALS`` logs in and puts on every key of the table (and
  a key of no one); clients with no credentials, a wrong password and an unknown user try too. A
  subscriber that may read everything (``operator``) counts (key, principal) pairs it receives that
  the table does not allow (target 0); ``owners_blocked`` counts allowed pairs that never arrived
  (target 0).
- **rtt**: a ``robot/command`` -> ``robot/state`` ping-pong between two clients (servo and sim)
  through each router, the two alternated in two rounds: p50/p99 of the round trip, microseconds.
- **connect_ms**: median time to open a client session (TLS handshake and login included).

    .venv/bin/python bench/trust.py [--pings 500]

Last line: ``BENCH trust unauthorized_accepted=... owners_blocked=... refused_logins=...
rtt_open_us_p50=... rtt_open_us_p99=... rtt_secure_us_p50=... rtt_secure_us_p99=...
connect_open_ms=... connect_secure_ms=...``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from kagami.runtime.certs import make_credentials  # noqa: E402
from kagami.runtime.session import open_session  # noqa: E402
from support.harness import free_port  # noqa: E402
from support.router import RouterProcess  # noqa: E402
from support.trust_probe import client as cfg, probe_unauthorized  # noqa: E402


def rtt(endpoint: str, creds: str, pings: int) -> np.ndarray:
    """Round trips (µs): servo puts robot/command, sim answers on robot/state."""
    robot = f"bench{uuid.uuid4().hex[:6]}"
    cmd, state = f"kagami/{robot}/robot/command", f"kagami/{robot}/robot/state"
    back = threading.Event()
    with open_session(cfg(endpoint, creds, "servo" if creds else "")) as servo, \
            open_session(cfg(endpoint, creds, "sim" if creds else "")) as sim:
        answer = sim.declare_publisher(state, express=True)
        sim_sub = sim.declare_subscriber(cmd, lambda s: answer.put(s.payload.to_bytes()))
        servo_sub = servo.declare_subscriber(state, lambda _: back.set())
        ping = servo.declare_publisher(cmd, express=True)
        deadline = time.monotonic() + 10
        while not (ping.matching_status.matching and answer.matching_status.matching) and time.monotonic() < deadline:
            time.sleep(0.01)
        out = []
        for i in range(pings + 20):
            back.clear()
            t0 = time.perf_counter_ns()
            ping.put(b"x" * 200)
            if back.wait(1.0) and i >= 20:  # 20 warm-up round trips
                out.append((time.perf_counter_ns() - t0) / 1e3)
        for e in (servo_sub, sim_sub, ping, answer):
            e.undeclare()
    return np.asarray(out)


def connect_ms(endpoint: str, creds: str, n: int = 5) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        open_session(cfg(endpoint, creds, "operator" if creds else "")).close()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pings", type=int, default=500, help="round trips per router")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        creds = Path(tmp)
        make_credentials(creds)
        open_ep, secure_ep = f"tcp/127.0.0.1:{free_port()}", f"tls/127.0.0.1:{free_port()}"
        routers = [RouterProcess("--listen", open_ep), RouterProcess("--credentials", str(creds), "--listen", secure_ep)]
        try:
            routers[0].wait_output(f"router listening on {open_ep}")
            routers[1].wait_output(f"router listening on {secure_ep}")
            probe = probe_unauthorized(secure_ep, creds)
            accepted, blocked, refused = probe.accepted, probe.blocked, probe.refused
            print(f"unauthorized pairs received {accepted}, allowed pairs missing {blocked}, bad logins refused "
                  f"{refused}/3", flush=True)
            halves = [(rtt(open_ep, "", args.pings // 2), rtt(secure_ep, str(creds), args.pings // 2)) for _ in range(2)]
            r_open = np.concatenate([h[0] for h in halves])  # alternated, so a change of load hits both alike
            r_secure = np.concatenate([h[1] for h in halves])
            c_open, c_secure = connect_ms(open_ep, ""), connect_ms(secure_ep, str(creds))
        finally:
            for r in routers:
                r.stop()

    def p(a: np.ndarray, q: float) -> int:
        return int(np.percentile(a, q)) if len(a) else -1

    print(f"round trip through the router (µs): open p50 {p(r_open, 50)} p99 {p(r_open, 99)} ({len(r_open)}); "
          f"secure p50 {p(r_secure, 50)} p99 {p(r_secure, 99)} ({len(r_secure)})")
    print(f"BENCH trust unauthorized_accepted={accepted} owners_blocked={blocked} refused_logins={refused} "
          f"rtt_open_us_p50={p(r_open, 50)} rtt_open_us_p99={p(r_open, 99)} rtt_secure_us_p50={p(r_secure, 50)} "
          f"rtt_secure_us_p99={p(r_secure, 99)} connect_open_ms={c_open:.1f} connect_secure_ms={c_secure:.1f}")
    return 0 if accepted == 0 and blocked == 0 and refused == 3 else 1


if __name__ == "__main__":
    sys.exit(main())
