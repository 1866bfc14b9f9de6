"""Every Zenoh key expression Kagami uses, with who publishes it, who reads it and at which rate.

Keys live under a robot namespace: ``kagami/<robot>/...``. :data:`TOPICS` is the one table;
``protocol/README.md`` is generated from it (``kagami keys --markdown``) and a test checks the two
agree. Services build keys with :func:`key` and never spell them by hand.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

from . import messages as m

ROOT = "kagami"
DEFAULT_ROBOT = "talos"
_SEGMENT = re.compile(r"^[A-Za-z0-9_\-]+$")


Delivery = Literal["stream", "command"]
"""How a key's samples travel when the network is congested:

- ``stream``: periodic data where only the newest sample matters (keypoints, frames, references,
  joint commands and states, status): a congested link drops samples, so a real-time loop never
  blocks on a slow subscriber;
- ``command``: operator requests where every sample matters (an e-stop, an utterance, a gripper
  command, a push): the publisher blocks rather than drop, and they go at a higher priority than
  the streams."""


@dataclass(frozen=True)
class Topic:
    """One key expression suffix (after ``kagami/<robot>/``) and its contract."""

    suffix: str
    message: type[m.Message]
    publishers: str
    subscribers: str
    rate: str
    doc: str
    delivery: Delivery = "stream"


TOPICS: tuple[Topic, ...] = (
    Topic("sensor/depth", m.DepthImage, "a depth camera (`kagami depth sim`, `play`, `realsense`; perception's built-in "
          "camera, `--body depth:sim:…`, `depth:rec:…`, `depth:realsense`), any tool",
          "perception (body detector, `--body depth`), console, `kagami depth record`", "~30 Hz",
          "Depth frames with camera intrinsics, binary encoding (Sec. III)."),
    Topic("sensor/depth/truth", m.BodyKeypoints, "the simulated depth camera (`kagami depth sim`, perception "
          "`--body depth:sim:…`)",
          "detector scoring, tests", "with each simulated frame",
          "Ground-truth keypoints of each simulated depth frame, in its camera frame (same header seq)."),
    Topic("perception/depth/keypoints", m.BodyKeypoints, "perception (body detector)", "console (depth view), scoring",
          "with each detected depth frame",
          "The detector's keypoints of one depth frame in its camera frame (optical: x right, y down, z forward; "
          "NaN-free, confidence 0 where not found); header.origin is the frame's header."),
    Topic("human/keypoints", m.BodyKeypoints, "perception, any external tool", "sync, console", "~14 Hz",
          "Human body keypoints (paper Sec. III)."),
    Topic("human/head", m.HeadPose, "perception", "sync, console", "~20 Hz",
          "Operator head pan/tilt from the face tracker (Sec. VI)."),
    Topic("speech/utterance", m.Utterance, "console, `kagami say`, any tool", "speech", "on demand",
          "Operator text to parse.", delivery="command"),
    Topic("speech/command", m.SpeechCommand, "speech", "sync (nudges), console (parse shown)", "per utterance",
          "Parse result of one utterance, or its rejection (Sec. V).", delivery="command"),
    Topic("servo/command", m.ServoCommand, "speech, console", "servo, sync (stop/estop/reset clear nudges)",
          "on demand", "stop / resume / estop / reset requests.", delivery="command"),
    Topic("hands/command", m.HandCommand, "speech, console", "servo", "on demand",
          "Hand open/close requests (bypass retargeting, Sec. V).", delivery="command"),
    Topic("sync/frame", m.TaskFrame, "sync", "retarget", "200 Hz",
          "Synchronized task-space targets (Sec. II-A)."),
    Topic("retarget/reference", m.JointReference, "retarget", "servo, console", "200 Hz (one per frame)",
          "Joint references from CCLIK (Secs. IV-VI)."),
    Topic("retarget/status", m.RetargetStatus, "retarget", "console", "5 Hz",
          "Nearest self-collision pair and active weights."),
    Topic("servo/status", m.ServoStatus, "servo", "console, tests", "10 Hz and on every mode change",
          "Servo mode, contact flag, observer residual, loop timing (Sec. VII)."),
    Topic("robot/command", m.JointCommand, "servo", "sim or a real robot", "200 Hz",
          "Position commands for position-controlled joints (Sec. VIII)."),
    Topic("robot/hands", m.HandCommand, "servo", "sim or a real robot", "on demand",
          "Gripper commands passed through by the servo.", delivery="command"),
    Topic("robot/state", m.JointState, "sim or a real robot", "servo, console", "200 Hz",
          "Measured joint state."),
    Topic("robot/imu", m.Imu, "sim or a real robot", "balance estimator, tests", "200 Hz",
          "Torso IMU: gyro and accelerometer (Sec. VII, Fig. 5)."),
    Topic("sim/contacts", m.ContactReport, "sim", "console, tests", "20 Hz",
          "Ground-truth contacts and object poses."),
    Topic("sim/wrench", m.ExternalWrench, "console, tests", "sim", "on demand",
          "Push a robot body (simulated person).", delivery="command"),
    Topic("perception/control", m.SourceControl, "console", "perception", "on demand",
          "Choose and start/stop the body motion source.", delivery="command"),
    Topic("health/*", m.ServiceHealth, "every service (`health/<service>`)", "console, `kagami status`", "1 Hz",
          "Rates, error counters and loop timing of a service."),
)

_BY_SUFFIX = {t.suffix: t for t in TOPICS}


def _check_segment(value: str, what: str) -> str:
    if not _SEGMENT.match(value):
        raise ValueError(f"invalid {what} {value!r}: use letters, digits, '_' or '-'")
    return value


def key(robot: str, suffix: str) -> str:
    """Full key expression ``kagami/<robot>/<suffix>`` for a suffix of :data:`TOPICS`."""
    _check_segment(robot, "robot name")
    if suffix not in _BY_SUFFIX and not suffix.startswith("health/"):
        raise KeyError(f"unknown key suffix {suffix!r}; known: {', '.join(_BY_SUFFIX)}")
    return f"{ROOT}/{robot}/{suffix}"


def health_key(robot: str, service: str) -> str:
    return key(robot, f"health/{_check_segment(service, 'service id')}")


def alive_key(robot: str, service: str) -> str:
    """Liveliness token key of a service: ``kagami/<robot>/@alive/<service>``."""
    return f"{ROOT}/{_check_segment(robot, 'robot name')}/@alive/{_check_segment(service, 'service id')}"


def alive_prefix(robot: str) -> str:
    return f"{ROOT}/{_check_segment(robot, 'robot name')}/@alive/*"


def topic_for_key(full_key: str) -> Topic:
    """The topic of a concrete key ``kagami/<robot>/<suffix>`` (raises KeyError when unknown)."""
    parts = full_key.split("/", 2)
    if len(parts) != 3 or parts[0] != ROOT:
        raise KeyError(f"{full_key!r} is not a kagami key (expected {ROOT}/<robot>/<suffix>)")
    suffix = parts[2]
    if suffix.startswith("health/"):
        return _BY_SUFFIX["health/*"]
    try:
        return _BY_SUFFIX[suffix]
    except KeyError:
        raise KeyError(f"unknown kagami key {full_key!r}; known suffixes: {', '.join(_BY_SUFFIX)}") from None


def resolve(robot: str, name: str) -> str:
    """Accept a full key, a suffix (``human/keypoints``) or a wildcard; return the full key."""
    if name.startswith(f"{ROOT}/"):
        return name
    return f"{ROOT}/{_check_segment(robot, 'robot name')}/{name}"


def markdown_table() -> str:
    """The key table of ``protocol/README.md``."""
    rows = ["| key (under `kagami/<robot>/`) | message | published by | read by | rate | delivery | meaning |",
            "|---|---|---|---|---|---|---|"]
    for t in TOPICS:
        rows.append(f"| `{t.suffix}` | `{t.message.__name__}` | {t.publishers} | {t.subscribers} | {t.rate} | "
                    f"{t.delivery} | {t.doc} |")
    rows.append("| `@alive/<service>` | liveliness token | every service | `kagami status`, console, tests | — | — | "
                "Present while the service runs; deleted when it exits or its lease expires. |")
    return "\n".join(rows)
