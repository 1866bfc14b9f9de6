"""Container health check: is a Kagami service alive on the Zenoh network, or is the router up?

    python deploy/healthcheck.py SERVICE_ID    # its liveliness token kagami/<robot>/@alive/<id> is seen
    python deploy/healthcheck.py --router      # a Zenoh client session to the router opens

Joins the network exactly as the services do, from the same environment (KAGAMI_MODE,
KAGAMI_CONNECT, KAGAMI_ROBOT, KAGAMI_CREDENTIALS and KAGAMI_USER (it logs in as the container's
own principal): see kagami.runtime.config), so a healthy service container is one whose token the
router delivers. Exit 0: healthy; 1: not (the reason on stderr).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from kagami.protocol import alive_key
from kagami.runtime import config as cfgmod
from kagami.runtime.session import open_session


def alive(session, robot: str, service_id: str, timeout_s: float) -> bool:  # noqa: ANN001 - a zenoh.Session
    """True when the network answers a liveliness query for the service's token within ``timeout_s``.

    Asked again until then: a query sent just as the session or the token comes up can miss it.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        replies = session.liveliness().get(alive_key(robot, service_id), timeout=max(0.1, min(1.0, left)))
        if any(reply.ok is not None for reply in replies):
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="healthcheck", description=__doc__.split("\n\n")[0])
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("service_id", nargs="?", help="service id whose liveliness token must be present")
    target.add_argument("--router", action="store_true", help="only check that a session to the router opens")
    parser.add_argument("--timeout-s", type=float, default=3.0, help="liveliness query timeout [default: 3.0]")
    args = parser.parse_args(argv)
    common = cfgmod.build(cfgmod.CommonConfig, None, os.environ, "KAGAMI")
    try:
        session = open_session(common.zenoh)
    except (RuntimeError, ValueError) as exc:
        print(f"unhealthy: {exc}", file=sys.stderr)
        return 1
    try:
        if args.router:
            return 0
        if alive(session, common.robot, args.service_id, args.timeout_s):
            return 0
        print(f"unhealthy: no liveliness token {alive_key(common.robot, args.service_id)} "
              f"via {','.join(common.zenoh.connect)}", file=sys.stderr)
        return 1
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
