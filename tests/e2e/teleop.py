"""The paper's experiment 1 (Sec. IX, Fig. 6), multimodal teleoperation, as measurements on a
running stack: inputs (a BVH clip, a face video, typed utterances), what is measured (forward
kinematics of the robot's measured joint state), and the experiment itself, written once for the
local process stack and the docker compose stack (``tests/e2e/test_experiment_teleop.py``).

Why a frozen clip: a moving clip keeps moving the hands, so a 5 cm nudge would drown in the
motion. The experiment first lets the real clip drive the body (the joint reference's right hand
is measured to follow its wave), then switches perception to one frame of the same clip held
still, lets the robot settle, and measures each command as the change of the settled hand
positions.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from kagami.perception import bvh
from kagami.protocol import (HeadPose, JointReference, JointState, ServiceHealth, ServoStatus, SourceControl,
                             SpeechCommand, Utterance)
from kagami.robot import RobotModel, build_model, load_profile
from support.harness import Collector, TestBus

CLIP = ("mocap", "cmu", "141_16_wave_hello.bvh")
CLIP_FPS = 60.0
FROZEN_FRAME = 20
"""Frame of the CMU wave clip held still: right hand raised forward-out, near shoulder height
(0.23 m ahead, 0.27 m out, 0.03 m above the shoulder), left arm hanging."""
FROZEN_NAME = "frozen.bvh"
FACE = ("faces", "skimage_astronaut.png")
VIDEO_NAME = "face.avi"
VIDEO_SIZE = (320, 240)
VIDEO_FPS = 20.0
FACE_SWING_PX = 70.0
FACE_PERIOD_S = 6.0
FOCAL_PX = 200.0
"""The face swings ±70 px at f = 200 px: operator pan ±atan(0.35) = ±0.34 rad."""

HANDS = {"right": "arm_right_7_link", "left": "arm_left_7_link"}
"""The retarget profile's hand descriptor frames (right_wrist, left_wrist)."""


# ------------------------------------------------------------------------------- inputs

def write_frozen_clip(clip_path: Path, out: Path, frame: int = FROZEN_FRAME, seconds: float = 2.0) -> Path:
    """The clip's ``frame`` repeated for ``seconds`` (a looped still pose, same skeleton and units)."""
    clip = bvh.load_bvh(clip_path, fps=CLIP_FPS)
    n = int(round(seconds / clip.frame_time))
    still = dataclasses.replace(clip, motion=np.repeat(clip.motion[frame:frame + 1], n, axis=0))
    bvh.save_bvh(still, out)
    return out


def write_face_video(photo: Path, out: Path, seconds: float = 12.0) -> Path:
    """A real face photograph swinging left and right (a head turning), MJPG, 320×240 at 20 fps."""
    import cv2

    img = cv2.imread(str(photo))
    assert img is not None, f"cannot read {photo}"
    img = cv2.resize(img, (VIDEO_SIZE[1], VIDEO_SIZE[1]))  # the square photo fills the height
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"MJPG"), VIDEO_FPS, VIDEO_SIZE)
    assert writer.isOpened()
    x0 = (VIDEO_SIZE[0] - VIDEO_SIZE[1]) / 2
    for k in range(int(seconds * VIDEO_FPS)):
        dx = FACE_SWING_PX * np.sin(2 * np.pi * k / (VIDEO_FPS * FACE_PERIOD_S))
        m = np.float32([[1, 0, x0 + dx], [0, 1, 0]])
        writer.write(cv2.warpAffine(img, m, VIDEO_SIZE, borderMode=cv2.BORDER_REPLICATE))
    writer.release()
    return out


def perception_args(body_clip: str, clip_dir: str, video: str, body: str = "bvh") -> list[str]:
    """Perception options of the experiment (flags; the compose stack gets the same as environment).
    ``body="depth:sim"``: the clip seen by the simulated depth camera and detected (Section III)."""
    return ["--body", f"{body}:{body_clip}", "--fps", str(CLIP_FPS), "--clip-dir", clip_dir,
            "--head", f"video:{video}", "--focal-px", str(FOCAL_PX)]


# ------------------------------------------------------------------------------- measurement

class Kinematics:
    """Forward kinematics of the measured robot state on the retarget's reduced model."""

    def __init__(self, profile: str = "talos") -> None:
        self.robot: RobotModel = build_model(load_profile(profile))
        self.model = self.robot.model
        self.data = self.model.createData()
        self.base = self.robot.frame_id(self.robot.profile.base_frame)

    def q(self, names: list[str], values: list[float]) -> np.ndarray:
        q = self.robot.q_reference.copy()
        for name, v in zip(names, values):
            if self.model.existJointName(name):
                q[self.robot.idx_q(name)] = v
        return q

    def hands(self, names: list[str], values: list[float]) -> dict[str, np.ndarray]:
        """Hand frame positions in the robot base frame (x forward, y left, z up), metres."""
        pin.framesForwardKinematics(self.model, self.data, self.q(names, values))
        base_inv = self.data.oMf[self.base].inverse()
        return {side: (base_inv * self.data.oMf[self.robot.frame_id(f)]).translation.copy()
                for side, f in HANDS.items()}


def joint(msg: JointState | JointReference, name: str) -> float:
    return float(msg.q[msg.names.index(name)])


@dataclasses.dataclass
class Settled:
    """Hand positions averaged over a still window of the measured state (and of the reference)."""

    state: dict[str, np.ndarray]
    reference: dict[str, np.ndarray]
    spread_m: float
    waited_s: float


class Teleop:
    """The operator's side of the experiment on any bus joined to the stack."""

    def __init__(self, bus: TestBus, kin: Kinematics) -> None:
        self.bus, self.kin = bus, kin
        self.states: Collector[JointState] = bus.collect("robot/state", JointState)
        self.refs: Collector[JointReference] = bus.collect("retarget/reference", JointReference)
        self.heads: Collector[HeadPose] = bus.collect("human/head", HeadPose)
        self.status: Collector[ServoStatus] = bus.collect("servo/status", ServoStatus)
        self.parsed: Collector[SpeechCommand] = bus.collect("speech/command", SpeechCommand)
        self.speech_health: Collector[ServiceHealth] = bus.collect("health/speech", ServiceHealth)
        self.say_pub = bus.publisher("speech/utterance", Utterance)
        self.control_pub = bus.publisher("perception/control", SourceControl)
        self.resumes = 0

    def hands_now(self) -> dict[str, np.ndarray]:
        m = self.states.messages[-1]
        return self.kin.hands(m.names, m.q)

    def say(self, text: str, timeout: float = 30.0) -> SpeechCommand:
        """Publish an utterance; returns its parse (speech/command)."""
        utterance = Utterance(header=self.say_pub.header(), text=text)
        self.say_pub.put(utterance)
        trace = utterance.header.trace()
        try:
            return self.parsed.wait_for(lambda c: c.header.origin == trace, timeout)
        except TimeoutError:
            health = self.speech_health.messages[-1:] or ["no health/speech"]
            raise AssertionError(f"no parse of {text!r} within {timeout} s; speech said: {health[0]}") from None

    def resume_tracking(self, timeout: float = 30.0) -> int:
        """Say "resume" until the servo tracks again (it refuses while a contact is present);
        returns how many times it had to be said (0: it was tracking)."""
        tries = 0
        deadline = time.monotonic() + timeout
        while self.status.messages[-1].mode != "tracking":
            assert time.monotonic() < deadline, f"servo not tracking after {tries} resumes: {self.status.messages[-1]}"
            self.say("resume")
            tries += 1
            try:
                self.status.wait_for(lambda m: m.mode == "tracking" and m.header.stamp_ns > time.monotonic_ns() - 2e8,
                                     timeout=3.0)
            except TimeoutError:
                pass
        return tries

    def freeze_body(self, clip: str = FROZEN_NAME) -> None:
        self.control_pub.put(SourceControl(header=self.control_pub.header(), action="start", source="bvh", item=clip))

    def _window(self, col: Collector, t0_ns: int) -> list:
        return [m for m in col.messages[-400:] if m.header.stamp_ns >= t0_ns]

    def modes_since(self, t0_ns: int) -> list[tuple[str, str]]:
        """(mode, reason) of every servo status change since ``t0_ns``."""
        out: list[tuple[str, str]] = []
        for m in list(self.status.messages):
            if m.header.stamp_ns >= t0_ns and (not out or out[-1] != (m.mode, m.reason)):
                out.append((m.mode, m.reason))
        return out

    def settle(self, since_ns: int = 0, window_s: float = 1.0, still_m: float = 0.003,
               timeout: float = 40.0) -> Settled:
        """Wait for a window of ``window_s``, starting after ``since_ns``, in which the servo only
        tracked and both hands stayed within ``still_m`` of their mean; the means. A servo that
        floated on a false contact is resumed first (counted in ``self.resumes``)."""
        t_start = time.monotonic()
        deadline = t_start + timeout
        spread = float("inf")
        while time.monotonic() < deadline:
            time.sleep(0.25)
            if self.status.messages[-1].mode != "tracking":
                self.resumes += self.resume_tracking()
                since_ns = max(since_ns, time.monotonic_ns())
                continue
            t0 = time.monotonic_ns() - int(window_s * 1e9)
            window = self._window(self.states, t0)
            if t0 < since_ns or len(window) < 20 or window[0].header.stamp_ns > t0 + 0.2e9:
                continue
            if any(m.mode != "tracking" for m in self._window(self.status, t0)):
                continue
            pos = [self.kin.hands(m.names, m.q) for m in window[::4]]
            mean = {s: np.mean([p[s] for p in pos], axis=0) for s in HANDS}
            spread = max(float(np.linalg.norm(p[s] - mean[s])) for p in pos for s in HANDS)
            if spread <= still_m:
                refs = self._window(self.refs, t0)[::4] or self.refs.messages[-1:]
                rpos = [self.kin.hands(m.names, m.q) for m in refs]
                rmean = {s: np.mean([p[s] for p in rpos], axis=0) for s in HANDS}
                return Settled(mean, rmean, spread, time.monotonic() - t_start)
        raise AssertionError(f"the hands did not settle within {timeout} s (spread {spread * 1000:.1f} mm "
                             f"over {window_s} s, want ≤ {still_m * 1000:.1f} mm); servo: "
                             f"{self.modes_since(int((t_start - 1) * 1e9))}")

    def wait_reference(self, side: str, moved_from: np.ndarray, at_least_m: float, timeout: float = 15.0) -> int:
        """Until the retarget reference's ``side`` hand is ``at_least_m`` from ``moved_from``; its stamp."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.refs.messages[-1]
            if np.linalg.norm(self.kin.hands(m.names, m.q)[side] - moved_from) >= at_least_m:
                return m.header.stamp_ns
            time.sleep(0.05)
        m = self.refs.messages[-1]
        raise AssertionError(f"the reference's {side} hand moved only "
                             f"{np.linalg.norm(self.kin.hands(m.names, m.q)[side] - moved_from) * 1e3:.1f} mm "
                             f"within {timeout} s")

    def joint_history(self, name: str, since_ns: int) -> tuple[np.ndarray, np.ndarray]:
        msgs = [m for m in list(self.states.messages) if m.header.stamp_ns >= since_ns]
        return (np.array([m.header.stamp_ns * 1e-9 for m in msgs]), np.array([joint(m, name) for m in msgs]))


def head_following(teleop: Teleop, since_ns: int, pan_joint: str, pan_sign: float) -> dict[str, float]:
    """How the robot's pan joint follows the operator's pan: the best lag (0..1 s) and the median
    |joint(t + lag) − sign·pan(t)| at that lag, over tracked head poses since ``since_ns``."""
    heads = [h for h in list(teleop.heads.messages) if h.header.stamp_ns >= since_ns and h.tracked]
    t_h = np.array([h.header.stamp_ns * 1e-9 for h in heads])
    pan = pan_sign * np.array([h.pan for h in heads])
    t_q, q = teleop.joint_history(pan_joint, since_ns)
    best = {"lag_s": float("nan"), "err_rad": float("inf")}
    for lag in np.arange(0.0, 1.0, 0.02):
        inside = (t_h + lag >= t_q[0]) & (t_h + lag <= t_q[-1])
        if inside.sum() < 20:
            continue
        err = float(np.median(np.abs(np.interp(t_h[inside] + lag, t_q, q) - pan[inside])))
        if err < best["err_rad"]:
            best = {"lag_s": float(lag), "err_rad": err}
    best.update(pan_range_rad=float(np.ptp(pan)) if len(pan) else 0.0,
                joint_range_rad=float(np.ptp(q)) if len(q) else 0.0, samples=float(len(heads)))
    return best
