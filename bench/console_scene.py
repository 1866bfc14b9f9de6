"""Console scene cost: one render tick (JointState -> Pinocchio FK of every visual part -> viser
frame updates for the robot and its ghost) on the real Talos profile, against the 30 Hz target.

Runs a real viser server in-process (no browser: the cost measured is the console's own).
Prints medians/percentiles and ends with one ``BENCH console_scene ...`` line.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from kagami.console.robot import load_robot
from kagami.console.scene import RobotScene
from kagami.console.state import ConsoleState
from kagami.console.views import SceneTracker
from kagami.protocol import Header, JointReference, JointState

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test support package
from support.harness import free_port  # noqa: E402

DURATION_S = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
"""Seconds of each part (in-process ticks, then the live console process); ~45 s in all by default."""


def live_rate(seconds: float) -> tuple[float, float]:
    """The console process fed JointState at 200 Hz: (robot poses drawn per second, input Hz)."""
    from kagami.protocol import ServiceHealth
    from support.harness import ServiceProcess, TestBus

    bus = TestBus()
    proc = ServiceProcess(bus, "console", ["--port", str(free_port())])
    try:
        proc.wait_alive(90)
        health = bus.collect("health/console", ServiceHealth)
        pub = bus.publisher("robot/state", JointState)
        pub.wait_matched(10)
        names = ["arm_left_4_joint", "arm_right_4_joint", "head_1_joint"]
        t0 = time.monotonic()
        k = 0
        first = None
        while time.monotonic() - t0 < seconds:
            q = [-1.0 + 0.5 * math.sin(0.02 * k), -0.6, 0.2 * math.sin(0.01 * k)]
            pub.put(JointState(header=pub.header(), names=names, q=q, qd=[0.0] * 3, tau=[0.0] * 3))
            k += 1
            if first is None and health.messages:
                first = health.messages[-1]
            time.sleep(0.005)
        last = health.messages[-1]
        if first is None or last is first:
            return float("nan"), k / seconds
        poses = last.counters.get("robot_poses", 0) - first.counters.get("robot_poses", 0)
        return poses / (last.uptime_s - first.uptime_s), k / seconds
    finally:
        proc.stop()
        bus.close()


def main() -> int:
    import viser

    robot = load_robot("talos")
    names = list(robot.reference_joints)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        scene = RobotScene(server, robot)
        state = ConsoleState()
        tracker = SceneTracker(robot)
        q0 = np.array([robot.q_reference[robot.poser.joints.idx_q[n]] for n in names])
        fk, intake, tick = [], [], []
        k = 0
        end = time.monotonic() + DURATION_S
        while time.monotonic() < end:
            q = (q0 + 0.3 * np.sin(0.05 * k + np.arange(len(names)))).tolist()
            h = Header(source="bench", seq=k, stamp_ns=time.monotonic_ns(), wall_ns=time.time_ns())
            t0 = time.perf_counter()
            state.on_state(JointState(header=h, names=names, q=q, qd=[0.0] * len(q), tau=[0.0] * len(q)))
            state.on_reference(JointReference(header=h, names=names, q=q[::-1], qd=[0.0] * len(q),
                                              qdd=[0.0] * len(q)))
            t1 = time.perf_counter()
            up = tracker.step(state.snapshot())
            t2 = time.perf_counter()
            with server.atomic():
                scene.pose_robot(up.robot)  # type: ignore[arg-type]
                scene.pose_ghost(up.ghost)  # type: ignore[arg-type]
            t3 = time.perf_counter()
            intake.append((t1 - t0) * 1e3)
            fk.append((t2 - t1) * 1e3 / 2)  # two bodies per tick
            tick.append((t3 - t0) * 1e3)
            k += 1
            time.sleep(0.002)
    finally:
        server.stop()
    fk_a, in_a, tick_a = np.array(fk), np.array(intake), np.array(tick)
    p = lambda a, q: float(np.percentile(a, q))  # noqa: E731
    print(f"parts per body: {len(robot.parts)}  ticks: {len(tick_a)}")
    print(f"intake (decode-free store of state+reference) ms: p50 {p(in_a, 50):.3f}  p99 {p(in_a, 99):.3f}")
    print(f"FK + geometry placements per body ms: p50 {p(fk_a, 50):.3f}  p99 {p(fk_a, 99):.3f}")
    print(f"whole tick (robot + ghost) ms: p50 {p(tick_a, 50):.3f}  p90 {p(tick_a, 90):.3f}  p99 {p(tick_a, 99):.3f}")
    hz50, hz99 = 1000.0 / p(tick_a, 50), 1000.0 / p(tick_a, 99)
    scene_hz, input_hz = live_rate(min(DURATION_S, 10.0))
    print(f"console process, JointState at {input_hz:.0f} Hz: robot drawn {scene_hz:.1f} times/s (render loop 30 Hz)")
    print(f"sustainable scene rate: {hz50:.0f} Hz at the median tick, {hz99:.0f} Hz at p99 (target >= 30 Hz)")
    print(f"BENCH console_scene parts={len(robot.parts)} fk_ms_p50={p(fk_a, 50):.3f} tick_ms_p50={p(tick_a, 50):.3f} "
          f"tick_ms_p99={p(tick_a, 99):.3f} max_hz_p50={hz50:.0f} max_hz_p99={hz99:.0f} scene_hz={scene_hz:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
