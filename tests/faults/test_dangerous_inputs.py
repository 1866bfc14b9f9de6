"""Dangerous but valid inputs (issue 18): keypoints teleporting between frames, hand targets far
out of reach, huge nudges, a burst of 100 "again" — through the real chain speech → sync →
retarget → servo → sim, the test playing the operator's keypoints. Every service survives, the
servo's per-tick command step stays within its own bound (``command_step_scale`` · q̇_max · dt:
the reference slew limit, clamping, the IK's limits and the nudge cap absorb the rest), and
tracking goes on once the inputs are normal again.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from kagami.perception.synthetic import arm_poses, body_points
from kagami.protocol import (BodyKeypoints, JointCommand, NudgeSpec, ServiceHealth, ServoCommand, ServoStatus,
                             SpeechCommand, Utterance)
from support.commands import max_step, servo_step_bound
from support.harness import Collector

SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")


class Operator:
    """Body keypoints at 14 Hz from a thread; ``shape`` maps (points, frame index) to what is sent."""

    def __init__(self, bus) -> None:  # noqa: ANN001
        self.pub = bus.publisher("human/keypoints", BodyKeypoints)
        left, right = arm_poses("idle", 0.0)
        self.rest = body_points(left, right, 0.0)
        self.shape = lambda pts, k: pts
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> Operator:
        assert self.pub.wait_matched(30)
        self.thread.start()
        return self

    def _run(self) -> None:
        k = 0
        while not self.stop.wait(1 / 14):
            pts = self.shape({n: p.copy() for n, p in self.rest.items()}, k)
            self.pub.put(BodyKeypoints(header=self.pub.header(), names=list(pts),
                                       points=[list(map(float, p)) for p in pts.values()],
                                       confidence=[1.0] * len(pts)))
            k += 1

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2)


def teleport(pts: dict[str, np.ndarray], k: int) -> dict[str, np.ndarray]:
    """Every other frame the whole body 2 m away and the wrists swapped."""
    if k % 2:
        pts = {n: p + np.array([2.0, -1.5, 0.5]) for n, p in pts.items()}
        pts["left_wrist"], pts["right_wrist"] = pts["right_wrist"], pts["left_wrist"]
    return pts


def out_of_reach(pts: dict[str, np.ndarray], _k: int) -> dict[str, np.ndarray]:
    """Both hands 3 m away from the shoulders."""
    pts["left_wrist"] = pts["left_shoulder"] + np.array([3.0, 1.0, 1.0])
    pts["right_wrist"] = pts["right_shoulder"] + np.array([-2.0, -3.0, -1.0])
    return pts


def _tracking(status: Collector[ServoStatus], resume, timeout: float = 120.0) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if status.messages and status.messages[-1].mode == "tracking":
            return
        resume()
        time.sleep(2.0)
    raise TimeoutError(f"servo not tracking within {timeout} s")


def test_dangerous_but_valid_inputs_move_nothing_abruptly(bus, start_service, talos):
    procs = [start_service("sim", timeout=60)]
    for name, args in (("servo", SERVO), ("retarget", ("--profile", "talos")), ("sync", ()), ("speech", ())):
        procs.append(start_service(name, *args, timeout=90))
    status = bus.collect("servo/status", ServoStatus)
    commands = bus.collect("robot/command", JointCommand)
    health = {p.service: bus.collect(f"health/{p.service}", ServiceHealth) for p in procs}
    control = bus.publisher("servo/command", ServoCommand)
    utter = bus.publisher("speech/utterance", Utterance)
    speech = bus.publisher("speech/command", SpeechCommand)
    assert control.wait_matched(30) and utter.wait_matched(30) and speech.wait_matched(30)
    op = Operator(bus).start()
    try:
        def resume() -> None:
            control.put(ServoCommand(header=control.header(), action="resume", reason="fault test"))

        _tracking(status, resume)
        time.sleep(2.0)  # the resume blend
        commands.clear()
        time.sleep(3.0)
        bound = servo_step_bound(talos)
        steps: dict[str, float] = {}
        modes_seen: dict[str, list] = {}
        where: dict[str, tuple] = {}
        for what, shape in (("teleporting keypoints", teleport), ("targets out of reach", out_of_reach)):
            commands.clear()
            op.shape = shape
            time.sleep(3.0)
            op.shape = lambda pts, k: pts
            time.sleep(2.0)
            steps[what] = max_step(list(commands.messages))
            modes_seen[what] = sorted({(m.mode, m.reason) for m in status.messages[-60:]})
            cm = list(commands.messages)
            pos = np.array([c.position for c in cm])
            d = np.abs(np.diff(pos, axis=0))
            i, jj = np.unravel_index(np.argmax(d), d.shape)
            where[what] = (cm[0].names[jj], float(d[i, jj]), i, len(cm))
        commands.clear()
        for _ in range(3):  # huge nudges, straight to sync (speech caps its own)
            speech.put(SpeechCommand(header=speech.header(), text="move right hand forward 500 cm",
                                     command=NudgeSpec(descriptor="right_wrist", displacement=[5.0, 0.0, -5.0]),
                                     describe="a huge nudge"))
        utter.put(Utterance(header=utter.header(), text="move right hand forward 5 cm"))
        for _ in range(100):
            utter.put(Utterance(header=utter.header(), text="again"))
        time.sleep(4.0)
        steps["huge nudges, 100 again"] = max_step(list(commands.messages))
        for what, step in steps.items():
            assert step <= bound, (what, step, bound, modes_seen.get(what), where.get(what))
        for p in procs:
            assert p.proc.poll() is None, f"{p.service} exited:\n{p.output()[-3000:]}"
        for name, col in health.items():  # every service still reports, without tick errors
            h = col.wait_for(lambda m: True, 15)
            assert h.counters.get("tick_errors", 0) == 0, (name, h.counters)
        # normal inputs again: tracking (after a resume where a fault halted it)
        _tracking(status, resume, 60)
    finally:
        op.close()
