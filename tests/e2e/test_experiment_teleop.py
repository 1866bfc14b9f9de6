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
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from kagami.protocol import HandCommandSpec, NudgeSpec
from kagami.runtime.dockerstack import Stack, base_image, compose_command, require_engine
from kagami.runtime.harness import REPO_ROOT, TestBus, shared_data

from .teleop import (CLIP, FACE, FROZEN_NAME, VIDEO_NAME, Kinematics, Teleop, head_following,  # noqa: TID252
                     joint, perception_args, write_face_video, write_frozen_clip)

pytestmark = [pytest.mark.slow]

SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")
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
        bus = TestBus(router=stack.router)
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


@pytest.mark.xfail(run=False, strict=True, reason=(
    "not automated yet: the sim's grippers cannot hold anything. In talos_reduced.urdf only "
    "gripper_<side>_motor_double_link turns with gripper_<side>_joint; the inner links and all three "
    "fingertips are fixed to the gripper base, so closing the hand (measured: the joint reaches -1.0 rad) "
    "moves no finger (MuJoCo fingertip displacement 0.000 m). The approach itself was scripted and works "
    "(--scene true, a still CMU frame, nudges sized from the object's pose in sim/contacts, sync "
    "--max-nudge-offset-m 0.8, a profile variant holding the hand's reference orientation: fingertip "
    "centre within 1.5 cm of the ball without touching it); the grasp needs the sim to model the "
    "finger linkage (the full Talos URDF's mimic joints, or a parallel-jaw proxy)."))
def test_teleop_scene_grasp_into_bin():
    """Experiment 1 with the scene: grasp an object, drop it in the bin, assert its final position
    (ContactReport.objects) inside the bin's volume (kagami.sim.scene BIN_CENTER / BIN_HALF)."""
    raise AssertionError("not written")
