"""The router killed and restarted (issue 18): a deployment whose services are Zenoh clients of one
router (compose, several hosts) loses every link at once when the router dies. Sim, servo and the
stand-in retarget (``tests/servo/ref_source.py``, 200 Hz references) run as clients of a real
router process (``python -m kagami.runtime.router``, the compose router's code) on loopback.

SIGKILL of the router → the servo halts on its own (its references and the robot state go stale;
the test, itself cut off, reads the time of the halt from the servo's log); the router restarted on
the same endpoint → every client links again by itself, the servo stays halted (no tracking before
an operator's resume), and after the resume it tracks again with no command step above its bound.
Timing is asserted only as a loose bound (CI is slow and busy).
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from kagami.protocol import JointCommand, ServoCommand, ServoStatus
from support.commands import max_step, servo_step_bound
from support.harness import ServiceProcess, TestBus, free_port
from support.netns import host_args
from support.operator import back_to_tracking, steady_tracking
from support.router import RouterProcess
from support.servo_log import mode_changes
from support.split_stack import REF_SOURCE

SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")
HALT_BOUND_S = 5.0
"""Loose bound on the servo's halt after the router died (its timeouts are 0.5 and 1 s here)."""


@pytest.fixture
def routed() -> Iterator[tuple[str, list[RouterProcess]]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    routers = [RouterProcess("--listen", endpoint)]
    try:
        routers[0].wait_output(f"router listening on {endpoint}")
        yield endpoint, routers
    finally:
        for r in routers:
            r.stop()


def test_router_killed_and_restarted_halts_then_resumes(routed, talos) -> None:
    endpoint, routers = routed
    bus = TestBus(router=endpoint)
    joins = host_args(endpoint)
    procs: list[ServiceProcess] = []
    upstream = None
    try:
        procs.append(ServiceProcess(bus, "sim", bus_args=joins).wait_alive(60))
        servo = ServiceProcess(bus, "servo", SERVO, bus_args=joins).wait_alive(60)
        procs.append(servo)
        upstream = subprocess.Popen([sys.executable, str(REF_SOURCE), *joins], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, start_new_session=True)
        status = bus.collect("servo/status", ServoStatus)
        commands = bus.collect("robot/command", JointCommand)
        pub = bus.publisher("servo/command", ServoCommand)
        assert pub.wait_matched(30)

        def resume() -> None:
            pub.put(ServoCommand(header=pub.header(), action="resume", reason="router fault test"))

        back_to_tracking(status, resume, 120)
        steady_tracking(status, resume)  # the halt below is the router's, not a hiccup's before it

        killed = time.time()
        routers[0].kill()
        time.sleep(3.0)  # past the 2 s lease: every client has lost its session
        status.clear()
        commands.clear()
        routers.append(RouterProcess("--listen", endpoint))
        routers[-1].wait_output(f"router listening on {endpoint}")
        back = time.monotonic()
        first = status.wait_for(lambda m: True, 60)  # the clients linked again by themselves
        linked = time.monotonic() - back
        assert first.mode == "halted", (first.mode, first.reason)
        time.sleep(2.0)  # no tracking before the operator's resume
        assert all(m.mode != "tracking" for m in status.messages), sorted({(m.mode, m.reason) for m in status.messages})
        halts = [(t, mode, why) for t, mode, why in mode_changes(servo.output()) if t >= killed - 0.01]
        assert halts and halts[0][1] == "halted", (halts, servo.output()[-2000:])
        halt_s = halts[0][0] - killed
        assert halt_s < HALT_BOUND_S, halts
        resumed = time.monotonic()
        resume()
        back_to_tracking(status, resume)
        print(f"router SIGKILL: servo halted after {halt_s * 1e3:.0f} ms ({halts[0][2]}); "
              f"statuses again {linked:.1f} s after the router was back, tracking {time.monotonic() - resumed:.2f} s after "
              "the operator's resume")
        time.sleep(1.5)  # the resume blend
        assert max_step(list(commands.messages)) <= servo_step_bound(talos)
        assert all(p.proc.poll() is None for p in procs)
    finally:
        if upstream is not None:
            upstream.kill()
            upstream.wait(5)
        for p in procs:
            p.stop()
        bus.close()
