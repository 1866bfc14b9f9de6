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


Who = tuple[str, ...]
"""Principals (see :data:`PRINCIPALS`) allowed to publish or read a key: the machine-readable
twin of a topic's prose, from which the Zenoh access control is generated."""


@dataclass(frozen=True)
class Principal:
    """One identity on the network: a Zenoh username and TLS certificate common name.

    ``ids`` are the service ids it announces besides its name (its ``health/<id>`` key and
    ``@alive/<id>`` liveliness token); ``reads_all``: it may subscribe to every key (the recorder,
    the operator's terminal tools)."""

    name: str
    doc: str
    ids: tuple[str, ...] = ()
    reads_all: bool = False

    @property
    def service_ids(self) -> tuple[str, ...]:
        return (self.name, *self.ids)


PRINCIPALS: tuple[Principal, ...] = (
    Principal("perception", "the perception service"),
    Principal("speech", "the speech service"),
    Principal("sync", "the sync service"),
    Principal("retarget", "the retarget service"),
    Principal("servo", "the servo service and `kagami servo` tools"),
    Principal("sim", "the simulator service"),
    Principal("console", "the operator console"),
    Principal("operator", "the operator's terminal tools: `kagami say`, `status`, `echo`, `sim push`",
              reads_all=True),
    Principal("recorder", "`kagami record`, `kagami replay` and `kagami depth record`", ids=("replay",),
              reads_all=True),
    Principal("camera", "a depth camera: `kagami depth sim`, `play`, `realsense`",
              ids=("depth-sim", "depth-play", "depth-realsense")),
    Principal("router", "the Zenoh router's own health check (joins as a client; liveliness only)"),
)
"""Every identity of the access-control list (the stack's services first, then the tools)."""


@dataclass(frozen=True)
class Topic:
    """One key expression suffix (after ``kagami/<robot>/``) and its contract.

    ``pub`` and ``sub`` name the :data:`PRINCIPALS` that may publish and read it (``publishers``
    and ``subscribers`` say the same in prose, for the README)."""

    suffix: str
    message: type[m.Message]
    publishers: str
    subscribers: str
    rate: str
    doc: str
    delivery: Delivery = "stream"
    pub: Who = ()
    sub: Who = ()

    @property
    def readers(self) -> Who:
        """Who may subscribe: :attr:`sub` and every principal that reads all keys."""
        return (*self.sub, *(p.name for p in PRINCIPALS if p.reads_all and p.name not in self.sub))


TOPICS: tuple[Topic, ...] = (
    Topic("sensor/depth", m.DepthImage, "a depth camera (`kagami depth sim`, `play`, `realsense`; perception's built-in "
          "camera, `--body depth:sim:…`, `depth:rec:…`, `depth:realsense`), any tool",
          "perception (body detector, `--body depth`), console, `kagami depth record`", "~30 Hz",
          "Depth frames with camera intrinsics, binary encoding (Sec. III).",
          pub=("camera", "perception", "recorder"), sub=("perception", "console")),
    Topic("sensor/depth/truth", m.BodyKeypoints, "the simulated depth camera (`kagami depth sim`, perception "
          "`--body depth:sim:…`)",
          "detector scoring, tests", "with each simulated frame",
          "Ground-truth keypoints of each simulated depth frame, in its camera frame (same header seq).",
          pub=("camera", "perception")),
    Topic("perception/depth/keypoints", m.BodyKeypoints, "perception (body detector)", "console (depth view), scoring",
          "with each detected depth frame",
          "The detector's keypoints of one depth frame in its camera frame (optical: x right, y down, z forward; "
          "NaN-free, confidence 0 where not found); header.origin is the frame's header.",
          pub=("perception",), sub=("console",)),
    Topic("human/keypoints", m.BodyKeypoints, "perception, `kagami replay`", "sync, console", "~14 Hz",
          "Human body keypoints (paper Sec. III).", pub=("perception", "recorder"), sub=("sync", "console")),
    Topic("human/head", m.HeadPose, "perception, `kagami replay`", "sync, console", "~20 Hz",
          "Operator head pan/tilt from the face tracker (Sec. VI).", pub=("perception", "recorder"),
          sub=("sync", "console")),
    Topic("speech/audio", m.AudioChunk, "`kagami listen` (microphone or --wav), `kagami replay`", "speech",
          "~20-50 chunks/s while listening",
          "Operator audio for the recognizer: 16 kHz mono PCM int16 chunks, binary encoding (Sec. V); a stream "
          "whose chunks leave a gap (start_sample) restarts its utterance.",
          pub=("operator", "recorder"), sub=("speech",)),
    Topic("speech/utterance", m.Utterance, "console, `kagami say`, `kagami replay`", "speech", "on demand",
          "Operator text to parse.", delivery="command", pub=("console", "operator", "recorder"), sub=("speech",)),
    Topic("speech/command", m.SpeechCommand, "speech", "sync (nudges), console (parse shown)", "per utterance",
          "Parse result of one utterance, or its rejection (Sec. V).", delivery="command",
          pub=("speech",), sub=("sync", "console")),
    Topic("servo/command", m.ServoCommand, "speech, console, operator tools", "servo, sync (stop/estop/reset clear nudges)",
          "on demand", "stop / resume / estop / reset requests.", delivery="command",
          pub=("speech", "console", "operator"), sub=("servo", "sync")),
    Topic("hands/command", m.HandCommand, "speech, console, operator tools", "servo", "on demand",
          "Hand open/close requests (bypass retargeting, Sec. V).", delivery="command",
          pub=("speech", "console", "operator"), sub=("servo",)),
    Topic("sync/frame", m.TaskFrame, "sync", "retarget, console", "200 Hz",
          "Synchronized task-space targets (Sec. II-A).", pub=("sync",), sub=("retarget", "console")),
    Topic("retarget/reference", m.JointReference, "retarget", "servo, console", "200 Hz (one per frame)",
          "Joint references from CCLIK (Secs. IV-VI).", pub=("retarget",), sub=("servo", "console")),
    Topic("retarget/status", m.RetargetStatus, "retarget", "console", "5 Hz",
          "Nearest self-collision pair and active weights.", pub=("retarget",), sub=("console",)),
    Topic("servo/status", m.ServoStatus, "servo", "console, tests", "10 Hz and on every mode change",
          "Servo mode, contact flag, observer residual, loop timing (Sec. VII).", pub=("servo",), sub=("console",)),
    Topic("robot/command", m.JointCommand, "servo", "sim or a real robot", "200 Hz",
          "Position commands for position-controlled joints (Sec. VIII).", pub=("servo",), sub=("sim",)),
    Topic("robot/hands", m.HandCommand, "servo", "sim or a real robot", "on demand",
          "Gripper commands passed through by the servo.", delivery="command", pub=("servo",), sub=("sim",)),
    Topic("robot/state", m.JointState, "sim or a real robot", "servo, console", "200 Hz",
          "Measured joint state.", pub=("sim",), sub=("servo", "console")),
    Topic("robot/imu", m.Imu, "sim (`--base floating`) or a real robot",
          "tests; the servo's torso orientation estimate (`kagami.servo.attitude`, not wired yet)", "200 Hz",
          "Torso IMU: gyro and accelerometer, each sample the mean over its interval (Sec. VII, Fig. 5).", pub=("sim",), sub=("servo", "console")),
    Topic("sim/contacts", m.ContactReport, "sim", "console, tests", "20 Hz",
          "Ground-truth contacts and object poses.", pub=("sim",), sub=("console",)),
    Topic("sim/wrench", m.ExternalWrench, "console, `kagami sim push`, tests", "sim", "on demand",
          "Push a robot body (simulated person).", delivery="command", pub=("console", "operator"), sub=("sim",)),
    Topic("perception/control", m.SourceControl, "console, operator tools", "perception", "on demand",
          "Choose and start/stop the body motion source.", delivery="command",
          pub=("console", "operator"), sub=("perception",)),
    Topic("console/audit", m.AuditEntry, "console", "recorder (kept in the .rrd), `kagami echo`", "on demand",
          "Audit trail: who did what in the console, when, and the answer (taking control included).",
          delivery="command", pub=("console",)),
    Topic("health/*", m.ServiceHealth, "every service (`health/<service>`)", "console, `kagami status`", "1 Hz",
          "Rates, error counters and loop timing of a service (each principal publishes only its own ids).",
          sub=("console",)),
)

_BY_SUFFIX = {t.suffix: t for t in TOPICS}


def _check_segment(value: str, what: str) -> str:
    if not _SEGMENT.match(value):
        raise ValueError(f"invalid {what} {value!r}: use letters, digits, '_' or '-'")
    return value


def principal(name: str) -> Principal:
    """The principal ``name``; KeyError naming the known ones otherwise."""
    for p in PRINCIPALS:
        if p.name == name:
            return p
    raise KeyError(f"unknown principal {name!r}; known: {', '.join(p.name for p in PRINCIPALS)}")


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
    rows = ["| key (under `kagami/<robot>/`) | message | published by | read by | rate | delivery | "
            "ACL: may publish / may read | meaning |",
            "|---|---|---|---|---|---|---|---|"]
    for t in TOPICS:
        pub = ", ".join(t.pub) if t.suffix != "health/*" else "each principal: its own `health/<id>`"
        rows.append(f"| `{t.suffix}` | `{t.message.__name__}` | {t.publishers} | {t.subscribers} | {t.rate} | "
                    f"{t.delivery} | {pub or '—'} / {', '.join(t.readers)} | {t.doc} |")
    rows.append("| `@alive/<service>` | liveliness token | every service | `kagami status`, console, tests | — | — | "
                "each principal: its own `@alive/<id>` / every principal | "
                "Present while the service runs; deleted when it exits or its lease expires. |")
    return "\n".join(rows)
