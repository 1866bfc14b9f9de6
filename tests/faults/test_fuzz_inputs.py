"""Fuzzing every input key of every service (issue 18): random bytes, truncated and type-confused
JSON, other messages' payloads, wrong encodings, NaN/Inf, huge arrays, 10 MB payloads, stale and
future stamps, sequence numbers going backwards (``support.fuzz``). Each real service process must
survive, count every payload the codec refuses as a decode error on that key (exactly: the test
decides with the same codec), keep publishing its health, and — for the servo and the sim — not
move the robot.

CI runs ~10^3 payloads per key (``KAGAMI_FUZZ_N`` to change); ``bench/faults.py --full`` ≥ 10^4.
"""

from __future__ import annotations

import os
import time
import zlib

import msgspec
import numpy as np
import pytest

from kagami.protocol import (ExternalWrench, HandCommand, JointCommand, JointState, ServiceHealth, ServoCommand,
                             SourceControl, Utterance, topic_for_key)
from kagami.protocol.examples import example
from support.fuzz import must_fail, payloads

N = int(os.environ.get("KAGAMI_FUZZ_N", "1000"))
ARM_STILL_RAD = 0.01
"""The robot's joints move less than this while its inputs are fuzzed (hands excepted: a valid
stale-stamped gripper command may still open a gripper)."""

_SAFE = {
    ServoCommand: lambda: msgspec.structs.replace(example(ServoCommand), action="stop"),
    HandCommand: lambda: msgspec.structs.replace(example(HandCommand), action="open"),
    ExternalWrench: lambda: msgspec.structs.replace(example(ExternalWrench), force=[0.0, 0.0, 0.0]),
    SourceControl: lambda: msgspec.structs.replace(example(SourceControl), action="stop"),
    Utterance: lambda: msgspec.structs.replace(example(Utterance), text="hello there"),
}
"""Bases whose valid variants (stale stamps, old seq) command nothing that moves the robot."""

CASES = {
    "servo": (("--state-timeout-s", "1.0"), ("retarget/reference", "robot/state", "hands/command", "servo/command")),
    "sim": ((), ("robot/command", "robot/hands", "sim/wrench")),
    "sync": ((), ("human/keypoints", "human/head", "speech/command", "servo/command")),
    "retarget": (("--profile", "talos"), ("sync/frame",)),
    "speech": ((), ("speech/utterance",)),
    "perception": (("--head", "none"), ("perception/control",)),
}


def _base(suffix: str, state: JointState | None):  # noqa: ANN202
    mtype = topic_for_key(f"kagami/talos/{suffix}").message
    if mtype is JointCommand and state is not None:  # the robot's own posture: a valid variant holds it
        return JointCommand(header=example(JointCommand).header, names=state.names[:2], position=state.q[:2],
                            velocity=[0.0, 0.0])
    return _SAFE.get(mtype, lambda: example(mtype))()


def _arm_spread(states: list[JointState]) -> float:
    states = [s for s in states if s.header.source == "sim"]  # not the fuzzer's own (valid, odd) states
    keep = [i for i, n in enumerate(states[0].names) if "gripper" not in n and "hand" not in n]
    q = np.array([s.q for s in states])[:, keep]
    return float(np.max(q.max(axis=0) - q.min(axis=0)))


@pytest.mark.parametrize("service", list(CASES))
def test_fuzzed_inputs_are_counted_and_never_crash_or_move(bus, start_service, service):
    args, keys = CASES[service]
    robot_state = None
    states = None
    if service in ("servo", "sim"):
        state_col = bus.collect("robot/state", JointState)
        if service == "servo":
            start_service("sim")
        proc = start_service(service, *args, timeout=60)
        state_col.wait_for(lambda m: True, 30)
        time.sleep(2.0)  # the robot settles from its start pose
        robot_state = state_col.messages[-1]
        states = state_col
    else:
        proc = start_service(service, *args, timeout=60)
    health = bus.collect(f"health/{service}", ServiceHealth)
    health.wait_for(lambda m: True, 15)
    bases = {k: _base(k, robot_state) for k in keys}
    others = [example(t) for t in (JointState, ServoCommand, HandCommand, Utterance)]
    expected: dict[str, int] = {}
    if states is not None:
        states.clear()
    for k in keys:
        mtype = type(bases[k])
        expected[k] = 0
        for payload, enc, _kind in payloads(bases[k], [o for o in others if type(o) is not mtype], N, seed=zlib.crc32(k.encode())):
            expected[k] += must_fail(payload, mtype, enc)
            bus.put_raw(k, payload, enc)
    deadline = 120.0
    h = health.wait_for(lambda m: all(m.counters.get(f"decode_errors:{k}", 0) >= expected[k] for k in keys),
                        deadline)
    for k in keys:  # exactly the refused ones: nothing lost, nothing valid refused
        assert h.counters.get(f"decode_errors:{k}", 0) == expected[k], (k, h.counters)
        assert expected[k] >= N // 2
    assert proc.proc.poll() is None, proc.output()[-3000:]
    time.sleep(1.5)
    assert health.messages[-1].header.stamp_ns > h.header.stamp_ns  # still publishing health
    assert health.messages[-1].counters.get("tick_errors", 0) == 0
    if states is not None:
        assert _arm_spread(list(states.messages)) < ARM_STILL_RAD
