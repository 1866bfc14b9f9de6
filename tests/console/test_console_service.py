"""The console process on a real Zenoh bus: it comes up, reports health, and survives bad input
(malformed payloads, NaN, wrong shapes, unknown joint names, out-of-order messages), counting it."""

from __future__ import annotations

import json

import pytest

from kagami.protocol import JointState, ServiceHealth, encode
from support.harness import ServiceProcess

pytestmark = pytest.mark.timeout(180)

ENC = "application/json;kagami.JointState/2"


def state(seq: int, names: list[str], q: list[float]) -> JointState:
    from kagami.protocol import Header
    return JointState(header=Header(source="sim", seq=seq, stamp_ns=1, wall_ns=1), names=names, q=q,
                      qd=[0.0] * len(q), tau=[0.0] * len(q))


def test_console_survives_bad_input_and_counts_it(bus, start_console) -> None:
    health = bus.collect("health/console", ServiceHealth)
    proc, url = start_console()
    assert url.startswith("http://127.0.0.1:")
    health.wait_for(lambda h: h.state == "ok", timeout=30)
    pub = bus.publisher("robot/state", JointState)
    assert pub.wait_matched(10)

    def wanted(h: ServiceHealth) -> bool:
        return (h.counters.get("decode_errors:robot/state", 0) >= 3 and h.counters.get("unknown_joint_names", 0) >= 1
                and h.counters.get("out_of_order:state", 0) >= 1 and h.counters.get("robot_poses", 0) >= 1)

    # a put can be lost while routes settle on a loaded machine (platform fact): repeat the whole
    # batch, each round with newer sequence numbers, until the console has counted all of it
    for base in range(100, 100 + 100 * 30, 100):
        good = state(base + 10, ["arm_left_4_joint"], [-1.0])
        bus.put_raw("robot/state", b"\x00not json", ENC)
        nan = json.loads(encode(good))
        nan["q"] = [float("nan")]
        bus.put_raw("robot/state", json.dumps(nan).encode(), ENC)  # Python writes NaN: must be rejected
        shape = json.loads(encode(good))
        shape["q"] = [1.0, 2.0]
        bus.put_raw("robot/state", json.dumps(shape).encode(), ENC)
        pub.put(good)
        pub.put(state(base + 11, ["arm_left_4_joint", "no_such_joint"], [-1.0, 0.0]))
        pub.put(state(base + 3, ["arm_left_4_joint"], [0.0]))  # older than base + 11 from the same source
        try:
            h = health.wait_for(wanted, timeout=2.0)
            break
        except TimeoutError:
            continue
    else:
        raise AssertionError(f"bad input not counted: {health.messages[-1].counters if health.messages else None}")
    assert h.state in ("ok", "degraded"), h.message  # still serving; the good states were drawn
    assert proc.proc.poll() is None
    assert proc.stop() == 0  # SIGTERM: clean exit
    assert "Traceback" not in proc.output()


def test_console_without_robot_model_runs(bus, start_console) -> None:
    health = bus.collect("health/console", ServiceHealth)
    proc, _ = start_console("--profile", "none")
    health.wait_for(lambda h: h.state == "ok", timeout=30)
    pub = bus.publisher("robot/state", JointState)
    assert pub.wait_matched(10)
    pub.put(state(1, ["a"], [0.0]))
    pub.put(state(2, ["a"], [0.1]))
    health.wait_for(lambda h: h.rates_in.get("robot/state", 0) > 0, timeout=15)
    assert proc.stop() == 0


def test_unknown_profile_is_a_clear_usage_error(bus) -> None:
    proc = ServiceProcess(bus, "console", ["--profile", "no-such-robot", "--port", "0"])
    assert proc.proc.wait(60) == 2
    assert "unknown robot 'no-such-robot'" in proc.output()
