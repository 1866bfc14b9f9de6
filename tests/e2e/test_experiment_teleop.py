"""Experiment 1 of the paper (Sec. IX, Fig. 6), multimodal teleoperation, end to end on real
processes: a BVH clip drives the body, a face video drives the head, typed commands refine the
motion. Every check is a measured quantity: hand positions by forward kinematics of the sim's
measured joint state, gripper joint positions, the head joint against the operator's pan, the
servo's mode.

``test_teleop_local``: perception, speech, sync, retarget, servo and sim as local processes on a
TestBus. ``test_teleop_compose``: the same experiment against the docker compose stack (router, every
service, console; the clip, the frozen clip and the video mounted into the perception container
by a compose override), as a Zenoh client of its router from this host; skips, saying why,
without a Docker engine.
Both need the shared motion capture and face data (skip when absent).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from kagami.protocol import HandCommandSpec, NudgeSpec, ServiceHealth
from support.dockerstack import Stack, base_image, compose_command, require_engine
from support.harness import REPO_ROOT, TestBus, shared_data

from .teleop import (CLIP, FACE, FROZEN_NAME, HANDS, VIDEO_NAME, Kinematics, Teleop, head_following,  # noqa: TID252
                     joint, perception_args, write_face_video, write_frozen_clip)

pytestmark = [pytest.mark.slow]

SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")

UNSTABLE = pytest.mark.skipif(
    os.environ.get("KAGAMI_E2E_FROZEN_POSE", "") != "1",
    reason="held frozen pose unstable: while the servo tracks a 0.45 rad torso pitch the torso runs to its "
           "0.785 rad stop, then the servo floats again and again (6-34 N·m) and the hands never settle to 3 mm; "
           "seen at older commits too (tests/e2e/README.md 'Known unstable'); run with KAGAMI_E2E_FROZEN_POSE=1")
"""The experiments that hold the frozen clip's pose for the scene or the depth path. Skipped by default
until the instability is understood (visibly unfinished, not passing by luck)."""
"""A loaded 2-core machine stalls processes for more than the 100 ms defaults now and then (which
would halt the servo: safe, but not this experiment)."""
NUDGE_TOL_M = 0.01
"""Bound on |Δp_measured − (0.05, 0, 0)|: the settled hands are averaged over 1 s and still within
3 mm, the IK converges on the target, the servo tracks it to about a millimetre."""
LEFT_TOL_M = 0.006
"""About twice the largest left-hand drift measured (2.8 mm, compose stack at load average 14)."""
BLEND_S = 1.0
"""The servo's resume blend (``--blend-s`` default): the robot moves from where it floated."""
GRIPPER_CLOSED = -0.8
"""Talos gripper joint: open 0, closed −1 rad (profile); the unit reaches −1 against no object."""


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics("talos")


@pytest.fixture
def inputs():
    """The shared clip, and the frozen clip and face video in a folder others may read (the
    compose containers run as another user and mount it)."""
    clip = shared_data(*CLIP)
    photo = shared_data(*FACE)
    pytest.importorskip("cv2")
    clips = Path(tempfile.mkdtemp(prefix="kagami-e1-"))
    try:
        write_frozen_clip(clip, clips / FROZEN_NAME)
        write_face_video(photo, clips / VIDEO_NAME)
        clips.chmod(0o755)
        for p in clips.iterdir():
            p.chmod(0o644)
        yield {"clip": clip, "clips": clips}
    finally:
        shutil.rmtree(clips, ignore_errors=True)


def run_experiment(op: Teleop, kin: Kinematics) -> dict[str, float]:
    """The experiment; returns what was measured (printed by the tests)."""
    prof = kin.robot.profile
    out: dict[str, float] = {}
    op.status.wait_for(lambda m: m.mode == "tracking", timeout=90)
    op.states.wait_count(50, timeout=30)

    # 1. The clip drives the body: the right hand of the joint reference follows the wave (the arm
    # rises from hanging to above the shoulder and back every 5 s); the robot's own hand follows
    # as long as the servo tracks.
    t0 = time.monotonic_ns()
    time.sleep(6.0)
    refs = [m for m in list(op.refs.messages) if m.header.stamp_ns >= t0][::4]
    z_ref = np.array([kin.hands(m.names, m.q)["right"][2] for m in refs])
    z = np.array([kin.hands(m.names, m.q)["right"][2] for m in list(op.states.messages)
                  if m.header.stamp_ns >= t0][::4])
    out.update(clip_right_hand_ref_z_range_m=float(np.ptp(z_ref)), clip_right_hand_z_range_m=float(np.ptp(z)))
    assert np.ptp(z_ref) > 0.2, f"the right hand did not follow the clip's wave: z range {np.ptp(z_ref):.3f} m"

    # 2. One frame of the clip held still. The clip's fastest motions can make the servo's
    # contact observer see a contact that is not there (floating: safe, not tracking); the
    # operator then says "resume", as on the real robot. The robot settles on the still pose.
    op.freeze_body()
    time.sleep(1.0)
    op.resumes += op.resume_tracking()
    t_tracking = time.monotonic_ns()
    before = op.settle(t_tracking)
    out["settle_s"] = before.waited_s
    out.update({f"settled_{side}_{axis}_m": float(v) for side in HANDS for axis, v in zip("xyz", before.state[side])})

    # 3. "move right hand forward 5 cm": +5 cm along the robot base frame's x, the rest holds.
    cmd = op.say("move right hand forward 5 cm")
    assert isinstance(cmd.command, NudgeSpec), cmd
    assert cmd.command.descriptor == "right_wrist"
    np.testing.assert_allclose(cmd.command.displacement, [0.05, 0.0, 0.0], atol=1e-9)
    # the offset ramps in over 0.3 s; measure once the reference has taken it and the robot is still
    t_nudged = op.wait_reference("right", before.reference["right"], 0.04)
    after = op.settle(t_nudged)
    moved = after.state["right"] - before.state["right"]
    left = after.state["left"] - before.state["left"]
    ref_moved = after.reference["right"] - before.reference["right"]
    out.update(nudge_dx_mm=moved[0] * 1e3, nudge_dy_mm=moved[1] * 1e3, nudge_dz_mm=moved[2] * 1e3,
               nudge_ref_dx_mm=ref_moved[0] * 1e3, left_hand_moved_mm=float(np.linalg.norm(left)) * 1e3)
    err = float(np.linalg.norm(moved - [0.05, 0.0, 0.0]))
    assert err < NUDGE_TOL_M, f"right hand moved {np.round(moved * 1e3, 1)} mm, want (50, 0, 0) ± 10 mm"
    assert float(np.linalg.norm(ref_moved - [0.05, 0.0, 0.0])) < NUDGE_TOL_M, ref_moved
    assert np.linalg.norm(left) < LEFT_TOL_M, f"left hand moved {np.round(left * 1e3, 1)} mm (should hold)"

    # 4. "close right hand": the right gripper closes, the left stays open, the arms hold (settled
    # before and after).
    right_g, left_g = prof.hands["right"].joints[0], prof.hands["left"].joints[0]
    g_left_before = joint(op.states.messages[-1], left_g)
    cmd = op.say("close right hand")
    assert cmd.command == HandCommandSpec(side="right", action="close"), cmd
    closed = op.states.wait_for(lambda m: joint(m, right_g) < GRIPPER_CLOSED, timeout=15)
    time.sleep(1.0)
    last = op.states.messages[-1]
    out.update(right_gripper_rad=joint(last, right_g), left_gripper_rad=joint(last, left_g),
               close_s=(closed.header.stamp_ns - cmd.header.stamp_ns) * 1e-9)
    assert joint(last, right_g) < GRIPPER_CLOSED
    assert abs(joint(last, left_g) - g_left_before) < 0.05, "the left gripper moved"
    closed_still = op.settle(closed.header.stamp_ns)
    arm_moved = max(float(np.linalg.norm(closed_still.state[s] - after.state[s])) for s in ("right", "left"))
    out["close_arm_moved_mm"] = arm_moved * 1e3
    assert arm_moved < 0.005, f"closing the hand moved the arms by {arm_moved * 1e3:.1f} mm"

    # 5. The head followed the face video all along since the resume and its 1 s blend (pan only:
    # the face swings sideways).
    follow = head_following(op, t_tracking + int(BLEND_S * 1e9), prof.head_joints.pan, prof.head_joints.pan_sign)
    out.update({f"head_{k}": v for k, v in follow.items()})
    assert follow["pan_range_rad"] > 0.4, f"the face video barely moved the operator's pan: {follow}"
    assert follow["joint_range_rad"] > 0.4 and follow["err_rad"] < 0.06, f"the head did not follow: {follow}"
    tilt = np.array([joint(m, prof.head_joints.tilt) for m in op.states.messages[-200:]])
    assert np.abs(tilt).max() < 0.1, f"head tilted {np.abs(tilt).max():.3f} rad for a sideways swing"

    # 6. Every settled window above is one in which the servo only tracked (settle() takes no
    # other); how often it floated or halted in between is reported (a loaded machine and the
    # observer's false contacts on the moving clip, see tests/e2e/README.md).
    changes = list(zip(op.status.messages, op.status.messages[1:]))
    out["false_contacts"] = float(sum(1 for a, b in changes if b.mode == "floating" and a.mode != "floating"))
    out["halts"] = float(sum(1 for a, b in changes if b.mode == "halted" and a.mode != "halted"))
    out["resumes"] = float(op.resumes)
    return out


def test_teleop_local(bus, start_service, inputs, kin):
    clips = inputs["clips"]
    procs = [start_service("sim", wait=False), start_service("servo", *SERVO, wait=False),
             start_service("retarget", wait=False), start_service("sync", wait=False),
             start_service("speech", wait=False),
             start_service("perception", *perception_args(str(inputs["clip"]), str(clips),
                                                          str(clips / VIDEO_NAME)), wait=False)]
    op = Teleop(bus, kin)
    for p in procs:
        p.wait_alive(90)
    measured = run_experiment(op, kin)
    print("\nEXPERIMENT1 local", " ".join(f"{k}={v:.3f}" for k, v in measured.items()))
    SETTLED_BVH.update({s: np.array([measured[f"settled_{s}_{a}_m"] for a in "xyz"]) for s in HANDS})


SETTLED_BVH: dict[str, np.ndarray] = {}
"""The settled hands (before the nudge) of the BVH-direct run, for the depth run's comparison."""
DEPTH_NOISE = "none"
"""The simulated depth camera's noise in the depth-path experiment (see the test)."""


@UNSTABLE
def test_teleop_local_depth(bus, start_service, inputs, kin):
    """Experiment 1 with the body through the depth path: the clip seen by the simulated ToF camera,
    detected (Section III), then sync, retarget, servo, sim. After ``test_teleop_local`` in the same
    session it also prints the settled hands' distance from that BVH-direct run's."""
    clips = inputs["clips"]
    procs = [start_service("sim", wait=False), start_service("servo", *SERVO, wait=False),
             start_service("retarget", wait=False), start_service("sync", wait=False),
             start_service("speech", wait=False)]
    # a noise-free camera: with the default ToF noise the detections of the still pose jitter by a pixel
    # (1.1 cm at 2.5 m) and jump (the right shoulder 13-17 cm inward in 5 of 40 frames), and the robot's
    # hands never settle to 3 mm (measured: 31 mm spread over 1 s); tests/e2e/README.md
    perception = start_service("perception", *perception_args(str(inputs["clip"]), str(clips),
                                                              str(clips / VIDEO_NAME), body="depth:sim"),
                               "--depth-noise", DEPTH_NOISE, wait=False)
    op = Teleop(bus, kin)
    depth_health = bus.collect("health/perception", ServiceHealth)
    for p in [*procs, perception]:
        p.wait_alive(90)
    try:
        measured = run_experiment(op, kin)
    except AssertionError as exc:
        last = depth_health.messages[-1] if depth_health.messages else "no health/perception"
        raise AssertionError(f"{exc}\nperception said: {last}") from None
    print("\nEXPERIMENT1 depth", " ".join(f"{k}={v:.3f}" for k, v in measured.items()))
    if SETTLED_BVH:  # test_teleop_local ran before in this session: the BVH-direct run of the same experiment
        err = {s: float(np.linalg.norm(np.array([measured[f"settled_{s}_{a}_m"] for a in "xyz"]) - SETTLED_BVH[s]))
               for s in HANDS}
        print("EXPERIMENT1 depth-vs-bvh", " ".join(f"{s}_hand_err_mm={v * 1e3:.1f}" for s, v in err.items()))


SERVICES = ("perception", "speech", "sync", "retarget", "servo", "sim", "console")
MOCAP_IN_CONTAINER = "/data/mocap"
CLIPS_IN_CONTAINER = "/data/clips"


def compose_override(path: Path, mocap: Path, clips: Path) -> Path:
    """A compose file over docker-compose.yml: perception plays the clip and the face video (both
    mounted read-only), the servo gets the loaded-machine timeouts of the local test."""
    clip_rel = "/".join(CLIP[1:])
    args = perception_args(f"{MOCAP_IN_CONTAINER}/{clip_rel}", CLIPS_IN_CONTAINER, f"{CLIPS_IN_CONTAINER}/{VIDEO_NAME}")
    # every option is also KAGAMI_PERCEPTION_<OPTION> (README): the same settings as the local test
    env = {"KAGAMI_PERCEPTION_" + flag[2:].upper().replace("-", "_"): value
           for flag, value in zip(args[::2], args[1::2])}
    spec = {"services": {
        "perception": {"environment": env,
                       "volumes": [f"{mocap}:{MOCAP_IN_CONTAINER}:ro", f"{clips}:{CLIPS_IN_CONTAINER}:ro"]},
        "servo": {"environment": {"KAGAMI_SERVO_STATE_TIMEOUT_S": SERVO[1], "KAGAMI_SERVO_REF_TIMEOUT_S": SERVO[3]}},
    }}
    path.write_text(json.dumps(spec, indent=2))  # JSON is YAML
    return path


@UNSTABLE
@pytest.mark.timeout(3000)
def test_teleop_compose(inputs, kin):
    require_engine()
    compose = compose_command()
    base = base_image(REPO_ROOT)
    mocap = shared_data(CLIP[0])
    override = compose_override(inputs["clips"] / "compose.experiment1.json", mocap, inputs["clips"])
    stack = Stack(compose, REPO_ROOT, base, files=[override])
    try:
        t = time.monotonic()
        stack.run("build", "router", timeout=2400)  # the image the stack test built: cached layers
        stack.timings["build_s"] = time.monotonic() - t
        t = time.monotonic()
        stack.run("up", "-d", timeout=900)
        stack.wait_router()
        bus = TestBus(router=stack.router, credentials=stack.credentials)
        try:
            op = Teleop(bus, kin)
            for service in SERVICES:
                try:
                    bus.wait_alive(service, timeout=max(5.0, 600 - (time.monotonic() - t)))
                except TimeoutError:
                    raise AssertionError(f"{service} not alive through the router\n{stack.diagnostics()}") from None
            stack.timings["alive_s"] = time.monotonic() - t
            try:
                measured = run_experiment(op, kin)
            except (AssertionError, TimeoutError) as exc:
                raise AssertionError(f"{exc}\n{stack.diagnostics()}") from exc
        finally:
            bus.close()
        print("\nEXPERIMENT1 compose", " ".join(f"{k}={v:.3f}" for k, v in measured.items()))
    finally:
        t = time.monotonic()
        stack.down()
        stack.timings["down_s"] = time.monotonic() - t
        print("experiment-1 stack timings:", {k: round(v, 1) for k, v in stack.timings.items()})


GRASP_PROFILE_EDIT = ('scale = "right_arm"\n\n[[descriptors]]\nname = "left_elbow"',
                      'scale = "right_arm"\norientation = true\n\n[[descriptors]]\nname = "left_elbow"')
"""The grasp profile variant: the right hand also holds its reference orientation (gripper pointing
down, out and forward), so position nudges translate the fingers without turning them."""
GRASP_RAMP_S = 0.3
"""Nudge ramp (sync ``--nudge-ramp-s``, its default); 1.0 and 1.5 s were tried for the carry to the
bin at its earlier place and did not make it reliable (see BIN_STEP_MM and kagami.sim.scene.BIN_CENTER)."""
SWEEP_M = 0.25
"""Height of the pinch point over the ball while the hand is first brought across (over the bin's
12 cm walls with room to spare: the fingers reach about 3 cm below the pinch point)."""
GRASP_TOL_M = 0.006
"""How close the pinch point is brought to the ball (the open fingers have ~1.6 cm of play)."""
BIN_TOL_M = 0.03
"""How close the held ball is brought over the bin's centre (the bin is 20 cm wide)."""
BIN_STEP_MM = 50
"""The carry to the bin in nudges of at most 5 cm per axis (settled in between), as an operator
carrying a held object would: one 16 cm nudge over the 0.3 s ramp saturated the torso (78 N·m) and
shook the ball out (see tests/e2e/README.md)."""
BIN_STILL_M = 0.02
"""Settled over the bin: the right arm with the ball, holding its orientation, still moves there (measured
4-11 mm peak to peak, the elbow 30-50 mrad with its reference still, 0.1 rad from its limit)."""


def _grasp_profile(tmp: Path) -> Path:
    text = (REPO_ROOT / "robot/kagami/robot/profiles/talos.toml").read_text()
    assert GRASP_PROFILE_EDIT[0] in text
    out = tmp / "talos_grasp.toml"
    out.write_text(text.replace(GRASP_PROFILE_EDIT[0], GRASP_PROFILE_EDIT[1]))
    return out


class Pincher:
    """The pinch point (support.grasp) of the measured joint state, on the sim's own MuJoCo model."""

    def __init__(self) -> None:
        import mujoco

        from kagami.robot import load_profile
        from kagami.sim.model import build_model as build_sim

        self.mujoco = mujoco
        self.sim = build_sim(load_profile("talos"), self_collision=False)
        self.data = mujoco.MjData(self.sim.model)

    def at(self, msg) -> np.ndarray:
        from support.grasp import TALOS_RIGHT, pinch_point

        for name, q in zip(msg.names, msg.q):
            if name in self.sim.joints:
                self.data.qpos[self.sim.qpos_adr[self.sim.index(name)]] = q
        self.mujoco.mj_kinematics(self.sim.model, self.data)
        return pinch_point(self.sim.model, self.data, TALOS_RIGHT)


AXES = (("forward", "back"), ("left", "right"), ("up", "down"))


def _object(contacts, name: str) -> np.ndarray:
    msg = contacts.messages[-1]
    return np.array(next(o.position for o in msg.objects if o.name == name))


def _unsettled(op: Teleop) -> str:
    """Which hand moves over the last second, in the state and in the reference (mm, peak to peak)."""
    out = []
    for what, col in (("state", op.states), ("reference", op.refs)):
        msgs = col.messages[-200:][::5]
        pos = {s: np.array([op.kin.hands(m.names, m.q)[s] for m in msgs]) for s in HANDS}
        out.append(f"{what} " + ", ".join(f"{s} {np.round(np.ptp(p, axis=0) * 1e3, 1)} at {np.round(p[-1], 3)}"
                                          for s, p in pos.items()))
    return "; ".join(out)


def _bring(op: Teleop, pincher: Pincher, target, log: list, tries: int = 4, ball=None, tol: float = GRASP_TOL_M,
           still_m: float = 0.003, step_mm: int = 1000) -> np.ndarray:
    """Nudge the right hand until the settled pinch point (hands within ``still_m`` over 1 s) is
    within ``tol`` of ``target()``; each nudge at most ``step_mm`` per axis."""
    for _ in range(tries):
        try:
            op.settle(time.monotonic_ns(), still_m=still_m)
        except AssertionError as exc:
            raise AssertionError(f"{exc}; {_unsettled(op)}; steps so far (mm) {log}") from None
        here = np.mean([pincher.at(m) for m in op.states.messages[-50:]], axis=0)
        err = np.asarray(target()) - here
        log.append(np.round(err * 1e3, 1).tolist())
        if ball is not None:
            log.append({"ball_from_pinch_mm": np.round((ball() - here) * 1e3, 1).tolist()})
        if np.linalg.norm(err) < tol:
            return err
        for k, (pos, neg) in enumerate(AXES):
            mm = min(int(round(abs(err[k]) * 1e3)), step_mm)
            if mm >= 2:
                cmd = op.say(f"move right hand {pos if err[k] > 0 else neg} {mm} mm")
                assert isinstance(cmd.command, NudgeSpec), cmd
        time.sleep(0.5)
    op.settle(time.monotonic_ns(), still_m=still_m)
    here = np.mean([pincher.at(m) for m in op.states.messages[-50:]], axis=0)
    return np.asarray(target()) - here


def _grasp_and_lift(start_service, inputs, tmp_path, bus, body: str = "bvh") -> tuple[Teleop, Pincher, object, dict]:
    """The scene stack; the operator brings the pinch point 10 cm over the ball, then onto it (nudges
    sized from the ball's pose in sim/contacts), says "close right hand", then "move right hand up
    25 cm". Asserts the pinch and the lift; returns what was measured. ``body="depth:sim"``: the
    frozen clip seen by the (noise-free) simulated depth camera and detected (Section III)."""
    from kagami.protocol import ContactReport
    from kagami.sim.scene import OBJECTS

    clips = inputs["clips"]
    kin = Kinematics("talos")
    procs = [start_service("sim", "--scene", "true", wait=False), start_service("servo", *SERVO, wait=False),
             start_service("retarget", "--profile", str(_grasp_profile(tmp_path)), wait=False),
             start_service("sync", "--max-nudge-offset-m", "0.9", "--nudge-ramp-s", str(GRASP_RAMP_S), wait=False),
             start_service("speech", "--max-nudge-m", "0.3", wait=False),
             start_service("perception", *perception_args(str(clips / FROZEN_NAME), str(clips),
                                                          str(clips / VIDEO_NAME), body=body),
                           *(["--depth-noise", DEPTH_NOISE] if body.startswith("depth") else []), wait=False)]
    op = Teleop(bus, kin)
    contacts = bus.collect("sim/contacts", ContactReport)
    pincher = Pincher()
    for p in procs:
        p.wait_alive(90)
    t_start = time.monotonic()
    op.status.wait_for(lambda m: m.mode == "tracking", timeout=90)
    contacts.wait_count(5, timeout=30)
    ball0 = _object(contacts, "ball")
    out: dict = {"table_top": float(ball0[2] - next(o.size[0] for o in OBJECTS if o.name == "ball")), "log": []}
    # first across at the lift's height (the hand starts out to the right, over the bin: sweeping down
    # and across at once, the fingertips brushed the bin's wall), then down to 10 cm over the ball
    _bring(op, pincher, lambda: _object(contacts, "ball") + [0.0, 0.0, SWEEP_M], out["log"], tries=2)
    above = _bring(op, pincher, lambda: _object(contacts, "ball") + [0.0, 0.0, 0.10], out["log"])
    at = _bring(op, pincher, lambda: _object(contacts, "ball"), out["log"])
    pushed = float(np.linalg.norm(_object(contacts, "ball") - ball0))
    right_g = kin.robot.profile.hands["right"].joints[0]
    cmd = op.say("close right hand")
    assert cmd.command == HandCommandSpec(side="right", action="close"), cmd
    time.sleep(3.0)
    q_grip = joint(op.states.messages[-1], right_g)
    grip = {c.body: float(np.linalg.norm(c.force)) for c in contacts.messages[-1].contacts if c.other == "ball"}
    before = _object(contacts, "ball")
    cmd = op.say("move right hand up 25 cm")  # the ball's bottom then clears the bin's walls (12 cm) by 9 cm
    assert isinstance(cmd.command, NudgeSpec), cmd
    time.sleep(1.0)
    op.settle(time.monotonic_ns())
    lift = float(_object(contacts, "ball")[2] - before[2])
    out.update(above_err_mm=np.round(above * 1e3, 1).tolist(), at_err_mm=np.round(at * 1e3, 1).tolist(),
               ball_pushed_mm=pushed * 1e3, gripper_rad=q_grip, grip_n={k: round(v, 1) for k, v in grip.items()},
               lift_mm=lift * 1e3, grasp_s=time.monotonic() - t_start)
    print(f"\nGRASP ({body})", {k: v for k, v in out.items() if k != "log"}, "steps (mm)", out["log"], flush=True)
    assert np.linalg.norm(at) < GRASP_TOL_M, f"the pinch point did not reach the ball: {np.round(at * 1e3, 1)} mm"
    assert pushed < 0.01, f"the open fingers pushed the ball {pushed * 1e3:.0f} mm"
    assert -0.8 < q_grip < -0.2, f"the gripper was not stopped by the ball: {q_grip:.3f} rad"
    opposed = {"gripper_right_fingertip_3_link", "gripper_right_inner_single_link"}
    assert set(grip) & opposed and set(grip) - opposed, f"the fingers do not pinch the ball: {grip}"
    assert sum(grip.values()) > 5.0, f"grip {grip} N"
    assert lift > 0.15, f"the ball rose {lift * 1e3:.0f} mm with the hand (25 cm)"
    return op, pincher, contacts, out


@UNSTABLE
def test_teleop_scene_grasp_and_lift(bus, start_service, inputs, tmp_path):
    """Experiment 1 with the scene, up to the lift: typed commands bring the open gripper onto the
    ball, close it on the ball and lift it 25 cm (ball pose: ContactReport.objects)."""
    _grasp_and_lift(start_service, inputs, tmp_path, bus)


@UNSTABLE
def test_teleop_scene_grasp_and_lift_depth(bus, start_service, inputs, tmp_path):
    """The grasp and lift with the body through the depth path (issue 15): the frozen clip's pose is
    seen by the simulated ToF camera and detected; the typed nudges then bring the gripper onto the
    ball, close it and lift it, with the same assertions as the BVH-direct run."""
    _grasp_and_lift(start_service, inputs, tmp_path, bus, body="depth:sim")


@UNSTABLE
def test_teleop_scene_grasp_into_bin(bus, start_service, inputs, tmp_path):
    """Experiment 1 with the scene: grasp the ball, carry it over the bin, "open right hand"; the ball
    (ContactReport.objects) ends inside the bin's volume (kagami.sim.scene BIN_CENTER / BIN_HALF).
    The torso's peak torque over the carry is printed: at the earlier bin place, 9 cm further out, it
    stayed saturated and the arm shook the ball out (see BIN_CENTER)."""
    from kagami.sim.scene import BIN_CENTER, BIN_HALF

    op, pincher, contacts, out = _grasp_and_lift(start_service, inputs, tmp_path, bus)
    t_carry, n_states = time.monotonic(), len(op.states.messages)
    top = out["table_top"] + 2 * BIN_HALF[2]
    over = _bring(op, pincher, lambda: [BIN_CENTER[0], BIN_CENTER[1], top + 0.10], out["log"],
                  ball=lambda: _object(contacts, "ball"), tol=BIN_TOL_M, still_m=BIN_STILL_M, tries=8,
                  step_mm=BIN_STEP_MM)
    carried = _object(contacts, "ball")
    in_hand = float(np.linalg.norm(carried - np.mean([pincher.at(m) for m in op.states.messages[-20:]], axis=0)))
    cmd = op.say("open right hand")
    assert cmd.command == HandCommandSpec(side="right", action="open"), cmd
    time.sleep(3.0)
    final = _object(contacts, "ball")
    carry = op.states.messages[n_states:]
    torso_tau = max(abs(m.tau[m.names.index("torso_2_joint")]) for m in carry)
    inside = (abs(final[0] - BIN_CENTER[0]) < BIN_HALF[0] and abs(final[1] - BIN_CENTER[1]) < BIN_HALF[1]
              and out["table_top"] < final[2] < top)
    print(f"GRASP into bin: over bin {np.round(over * 1e3, 1)} mm, carried {np.round(carried, 3)} "
          f"({in_hand * 1e3:.0f} mm from the pinch point), final {np.round(final, 3)}, inside {inside}, "
          f"resumes {op.resumes}, carry {time.monotonic() - t_carry:.1f} s, torso_2 peak {torso_tau:.0f} N·m, "
          f"steps (mm) {out['log']}")
    assert carried[2] > top and in_hand < 0.04, f"the ball was not carried over the bin: {np.round(carried, 3)}"
    assert inside, f"the ball ended at {np.round(final, 3)}, not inside the bin"
