"""An operator's e-stop button as its own process (``bench/faults.py``): publishes the ServoCommand
named by each line on stdin (``estop``, ``reset``, ``resume``, ``stop``) on ``servo/command`` and
prints ``sent <action> <monotonic ns before the put>``. Run with the bus flags of
:meth:`support.harness.TestBus.client_args`; the caller may start it favoured (real-time), as an
e-stop button's process should be, so the measurement is of the path from the button on."""

from __future__ import annotations

import sys
import time

from kagami.protocol import ServoCommand
from kagami.runtime import CommonConfig, Node, ZenohConfig


def main(argv: list[str]) -> int:
    args = dict(zip(argv[::2], argv[1::2]))
    common = CommonConfig(robot=args.get("--robot", "talos"), service_id="estop-button",
                          zenoh=ZenohConfig(mode="peer", connect=(args["--connect"],), listen=("tcp/127.0.0.1:0",),
                                            lease_ms=2000))
    with Node("estop-button", common, announce=False) as node:
        pub = node.publisher("servo/command", ServoCommand)
        if not pub.wait_matched(30):
            print("no servo", flush=True)
            return 1
        print("ready", flush=True)
        for line in sys.stdin:
            action = line.strip()
            if not action:
                continue
            t0 = time.monotonic_ns()
            pub.put(ServoCommand(header=pub.header(), action=action, reason="bench button"))  # type: ignore[arg-type]
            print(f"sent {action} {t0}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
