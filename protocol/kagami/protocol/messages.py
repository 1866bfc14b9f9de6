"""Every message Kagami exchanges, as msgspec Structs.

This module is the single definition of the wire types: services import them and never
re-declare them. All messages are frozen and carry a :class:`Header`. Construction and decoding
both run ``__post_init__``, which validates shapes and rejects NaN/Inf, so a malformed message can
neither be built nor received (decoding turns the failure into a typed
:class:`kagami.protocol.codec.DecodeError`).

Units: metres, radians, seconds, newtons, newton-metres. Vectors are plain lists so the wire
format stays readable without Python (JSON). A message that carries one large array (an image)
names that ``bytes`` field in ``BLOB``; it travels in the binary encoding instead
(:mod:`kagami.protocol.binary`), never as a JSON list.
"""

from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal, Union

import msgspec
from msgspec import Meta, Struct

from . import pixels as px
from .pixels import DepthEncoding

# ---------------------------------------------------------------- common pieces

Vec3 = Annotated[list[float], Meta(min_length=3, max_length=3, description="x, y, z")]
Quat = Annotated[list[float], Meta(min_length=4, max_length=4, description="w, x, y, z")]
Name = Annotated[str, Meta(min_length=1, max_length=128)]
NameList = Annotated[list[Name], Meta(max_length=512)]
FloatList = Annotated[list[float], Meta(max_length=512)]
Side = Literal["left", "right", "both"]
HandAction = Literal["open", "close"]
ServoMode = Literal["tracking", "floating", "halted", "estop"]


class Trace(Struct, frozen=True, forbid_unknown_fields=True):
    """Identity of one published message, used to trace latency across hops."""

    source: Name
    seq: Annotated[int, Meta(ge=0)]
    stamp_ns: Annotated[int, Meta(ge=0, description="source monotonic clock (CLOCK_MONOTONIC), ns")]
    wall_ns: Annotated[int, Meta(ge=0, description="source wall clock (Unix epoch), ns")]


class Header(Struct, frozen=True, forbid_unknown_fields=True):
    """Stamp of a message plus the newest upstream sensor input it was derived from.

    ``origin`` is copied hop to hop (keypoints -> task frame -> joint reference -> joint
    command), so any subscriber can compute end-to-end and per-hop latency: per hop from the
    ``stamp_ns`` of consecutive messages sharing an origin, end to end from ``origin.stamp_ns``.
    Monotonic stamps compare only between processes of one host; across hosts use ``wall_ns``.
    """

    source: Name
    seq: Annotated[int, Meta(ge=0, description="per-service sequence number, increasing (gaps allowed)")]
    stamp_ns: Annotated[int, Meta(ge=0, description="source monotonic clock (CLOCK_MONOTONIC), ns")]
    wall_ns: Annotated[int, Meta(ge=0, description="source wall clock (Unix epoch), ns")]
    origin: Trace | None = None

    def trace(self) -> Trace:
        """This message as the origin of messages derived from it (keeps an existing origin)."""
        if self.origin is not None:
            return self.origin
        return Trace(self.source, self.seq, self.stamp_ns, self.wall_ns)


def _finite(field: str, values: object) -> None:
    """Raise ValueError when ``values`` (a float or nested lists of floats) holds NaN/Inf."""
    if isinstance(values, (int, float)):
        if not math.isfinite(values):
            raise ValueError(f"{field} must be finite, got {values!r}")
        return
    for i, v in enumerate(values):  # type: ignore[arg-type]
        if isinstance(v, list):
            _finite(f"{field}[{i}]", v)
        elif not math.isfinite(v):
            raise ValueError(f"{field}[{i}] must be finite, got {v!r}")


def _same_length(**fields: list | None) -> None:
    """Raise ValueError unless every non-None list has the same length."""
    lengths = {k: len(v) for k, v in fields.items() if v is not None}
    if len(set(lengths.values())) > 1:
        detail = ", ".join(f"{k}={n}" for k, n in lengths.items())
        raise ValueError(f"length mismatch: {detail}")


def _unique(field: str, names: list[str]) -> None:
    if len(set(names)) != len(names):
        raise ValueError(f"{field} must not repeat names")


class Message(Struct, frozen=True, forbid_unknown_fields=True):
    """Base of every top-level message: a header and a schema version."""

    VERSION: ClassVar[int] = 1
    BLOB: ClassVar[str | None] = None
    """Name of the message's one ``bytes`` field holding a large array, or None (a JSON message).
    A message with a blob travels in the binary encoding (``kagami.protocol.binary``), never as JSON."""
    header: Header

    def blob_summary(self) -> dict[str, object]:
        """A short description of the blob (printed by ``kagami echo`` instead of the bytes)."""
        return {"bytes": len(getattr(self, self.BLOB))} if self.BLOB else {}


# ---------------------------------------------------------------- sensors

MAX_IMAGE_SIDE = 4096
"""Largest width or height of an image, pixels."""


class DepthImage(Message, frozen=True, forbid_unknown_fields=True):
    """One frame of a depth (time-of-flight) camera, the input of the body tracker (paper Section III).

    ``data`` holds ``height`` rows of ``width`` pixels, top row first, little-endian, no row padding;
    ``encoding`` (:mod:`kagami.protocol.pixels`): ``16UC1`` uint16 millimetres, 0 = no return;
    ``32FC1`` float32 metres, NaN (or 0.0) = no return, ±Inf and negative values rejected. The depth
    of a pixel is its z in the camera's optical frame ``frame`` (x right, y down, z forward; pinhole
    intrinsics in pixels): pixel (u, v) at depth z is the point ((u - cx) z / fx, (v - cy) z / fy, z).

    ``data`` is the message's blob: it travels only in the binary encoding. :meth:`from_array` builds
    a frame from any 2-D uint16 or float32 array (numpy included) and :meth:`to_array` gives the
    pixels as a 2-D view, ``np.asarray(image.to_array())`` a (height, width) array without a copy.
    """

    BLOB: ClassVar[str | None] = "data"
    width: Annotated[int, Meta(ge=1, le=MAX_IMAGE_SIDE, description="pixels per row")]
    height: Annotated[int, Meta(ge=1, le=MAX_IMAGE_SIDE, description="rows")]
    encoding: DepthEncoding
    fx: Annotated[float, Meta(gt=0.0, description="focal length along x, pixels")]
    fy: Annotated[float, Meta(gt=0.0, description="focal length along y, pixels")]
    cx: Annotated[float, Meta(description="principal point x, pixels")]
    cy: Annotated[float, Meta(description="principal point y, pixels")]
    data: Annotated[bytes, Meta(description="the pixels (the blob, carried after the metadata)")]
    frame: Name = "depth_camera"

    def __post_init__(self) -> None:
        _finite("intrinsics", [self.fx, self.fy, self.cx, self.cy])
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be > 0, got fx={self.fx}, fy={self.fy}")
        if not (1 <= self.width <= MAX_IMAGE_SIDE and 1 <= self.height <= MAX_IMAGE_SIDE):
            raise ValueError(f"image of {self.width}x{self.height}: each side must be 1..{MAX_IMAGE_SIDE} pixels")
        if self.encoding not in px.BYTES_PER_PIXEL:
            raise ValueError(f"unknown pixel encoding {self.encoding!r}; known: {', '.join(px.BYTES_PER_PIXEL)}")
        need = self.width * self.height * px.BYTES_PER_PIXEL[self.encoding]
        if len(self.data) != need:
            raise ValueError(f"data holds {len(self.data)} bytes; a {self.encoding} image of "
                             f"{self.width}x{self.height} needs {need}")
        if self.encoding == "32FC1":
            problem = px.float32_depth_problem(self.data)
            if problem:
                raise ValueError(problem)

    @classmethod
    def from_array(cls, header: Header, array: object, *, fx: float, fy: float, cx: float, cy: float,
                   frame: str = "depth_camera") -> DepthImage:
        """A frame from a 2-D (height, width) array of uint16 millimetres or float32 metres: a numpy
        array or anything with the buffer protocol (the encoding follows the element type)."""
        px.require_little_endian_host()
        view = memoryview(array)  # type: ignore[arg-type]
        if view.ndim != 2:
            raise ValueError(f"a depth image is a 2-D (height, width) array, got {view.ndim} dimension(s)")
        encoding = px.ENCODING_OF_FORMAT.get(view.format.lstrip("<=@"))
        if encoding is None:
            raise ValueError(f"pixels of buffer format {view.format!r}: use uint16 millimetres (16UC1) "
                             "or float32 metres (32FC1), native byte order")
        height, width = view.shape
        return cls(header=header, width=width, height=height, encoding=encoding,  # type: ignore[arg-type]
                   fx=fx, fy=fy, cx=cx, cy=cy, data=view.tobytes(), frame=frame)

    def to_array(self) -> memoryview:
        """The pixels as a read-only 2-D (height, width) view of uint16 or float32 (no copy)."""
        px.require_little_endian_host()
        return memoryview(self.data).cast(px.FORMAT[self.encoding], shape=[self.height, self.width])

    def blob_summary(self) -> dict[str, object]:
        nearest_farthest = px.range_m(self.encoding, self.data)
        return {"bytes": len(self.data), "pixels": self.width * self.height,
                "no_return": px.no_return_count(self.encoding, self.data),
                "min_m": None if nearest_farthest is None else round(nearest_farthest[0], 4),
                "max_m": None if nearest_farthest is None else round(nearest_farthest[1], 4)}


# ---------------------------------------------------------------- human streams

HUMAN_KEYPOINTS: tuple[str, ...] = ("head", "neck", "left_shoulder", "right_shoulder", "left_elbow",
                                    "right_elbow", "left_wrist", "right_wrist", "waist")
"""Keypoint names the perception stream provides in :class:`BodyKeypoints` (its docstring lists them)."""


class BodyKeypoints(Message, frozen=True, forbid_unknown_fields=True):
    """Human body keypoints (paper Section III, ~14 Hz).

    ``frame`` names the coordinate frame; the default ``human`` frame is right-handed with z up,
    x forward (out of the person's chest) and y to the person's left, origin between the feet.
    Descriptor names: head, neck, left_shoulder, right_shoulder, left_elbow, right_elbow,
    left_wrist, right_wrist, waist (others are allowed and ignored by retargeting).
    """

    names: NameList
    points: Annotated[list[Vec3], Meta(max_length=512, description="N x 3 positions, metres")]
    confidence: Annotated[list[Annotated[float, Meta(ge=0.0, le=1.0)]], Meta(max_length=512)]
    frame: Name = "human"

    def __post_init__(self) -> None:
        _same_length(names=self.names, points=self.points, confidence=self.confidence)
        _unique("names", self.names)
        _finite("points", self.points)
        _finite("confidence", self.confidence)


class HeadPose(Message, frozen=True, forbid_unknown_fields=True):
    """Operator head pan/tilt from the face tracker (paper Section VI, ~20 Hz).

    pan > 0 turns the head to the operator's left, tilt > 0 looks up. ``tracked`` is False while
    the face is lost; the angles then repeat the last tracked value and must not drive motion.
    """

    pan: float
    tilt: float
    tracked: bool = True

    def __post_init__(self) -> None:
        _finite("pan", self.pan)
        _finite("tilt", self.tilt)


class Utterance(Message, frozen=True, forbid_unknown_fields=True):
    """Text the operator said or typed, to be parsed by the speech service."""

    text: Annotated[str, Meta(max_length=500)]
    operator: Name = "operator"


AUDIO_SAMPLE_RATE = 16000
"""The one sample rate of ``AudioChunk`` (Hz): what the recognizer's acoustic model was trained on."""
MAX_AUDIO_CHUNK_SAMPLES = 16000
"""Longest audio chunk, samples (1 s at 16 kHz); sources send 20-100 ms chunks."""


class AudioChunk(Message, frozen=True, forbid_unknown_fields=True):
    """A run of operator audio for the speech recognizer (paper Section V: the operator speaks).

    ``samples`` holds mono PCM, signed 16-bit little-endian, at ``sample_rate`` (16000 Hz only: a
    chunk at another rate is rejected rather than resampled), 1..``MAX_AUDIO_CHUNK_SAMPLES``
    samples; its length must be even (whole samples). ``stream`` names one continuous recording
    (a microphone session, a file): ``start_sample`` is the index of the chunk's first sample in it,
    so a receiver sees gaps and reordering; ``end`` marks the stream's last chunk (a file is over, the
    microphone closed). ``samples`` is the message's blob: it travels only in the binary encoding.
    """

    BLOB: ClassVar[str | None] = "samples"
    sample_rate: Annotated[int, Meta(ge=1, le=192000, description="samples per second; must be 16000")]
    start_sample: Annotated[int, Meta(ge=0, description="index of the first sample in the stream")]
    samples: Annotated[bytes, Meta(description="mono PCM int16 little-endian (the blob)")]
    stream: Name = "microphone"
    end: bool = False

    def __post_init__(self) -> None:
        if self.sample_rate != AUDIO_SAMPLE_RATE:
            raise ValueError(f"sample_rate {self.sample_rate} Hz: audio chunks are {AUDIO_SAMPLE_RATE} Hz mono "
                             "int16 (resample at the source)")
        n = len(self.samples)
        if n % 2:
            raise ValueError(f"samples holds {n} bytes, not a whole number of int16 samples")
        if not (2 <= n <= 2 * MAX_AUDIO_CHUNK_SAMPLES) and not (n == 0 and self.end):
            raise ValueError(f"a chunk holds 1..{MAX_AUDIO_CHUNK_SAMPLES} samples (an end-of-stream chunk may "
                             f"be empty), got {n // 2}")

    @property
    def n_samples(self) -> int:
        return len(self.samples) // 2

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.sample_rate

    def blob_summary(self) -> dict[str, object]:
        px.require_little_endian_host()
        view = memoryview(self.samples).cast("h")
        peak = max((abs(v) for v in view), default=0)
        return {"bytes": len(self.samples), "samples": self.n_samples, "seconds": round(self.duration_s, 4),
                "peak": peak}


# ---------------------------------------------------------------- speech commands

class HandCommandSpec(Struct, frozen=True, forbid_unknown_fields=True, tag="hand", tag_field="kind"):
    """Open or close a hand (routed to the servo's hand interface, bypassing retargeting)."""

    side: Side
    action: HandAction


class NudgeSpec(Struct, frozen=True, forbid_unknown_fields=True, tag="nudge", tag_field="kind"):
    """Task nudge (paper Section V): p_d = p_r + Δp on one descriptor, in the robot base frame.

    Robot frame: x forward, y to the robot's left, z up.
    """

    descriptor: Name
    displacement: Vec3

    def __post_init__(self) -> None:
        _finite("displacement", self.displacement)


class StopSpec(Struct, frozen=True, forbid_unknown_fields=True, tag="stop", tag_field="kind"):
    """Stop: hold the current posture (servo halts) and clear active nudges."""


class ResumeSpec(Struct, frozen=True, forbid_unknown_fields=True, tag="resume", tag_field="kind"):
    """Resume tracking (from halted or floating), blending from the current posture."""


class EStopSpec(Struct, frozen=True, forbid_unknown_fields=True, tag="estop", tag_field="kind"):
    """Emergency stop: latches until an explicit reset."""


class ResetSpec(Struct, frozen=True, forbid_unknown_fields=True, tag="reset", tag_field="kind"):
    """Reset: clear nudges; release a latched e-stop (the servo then waits for resume)."""


class RejectionSpec(Struct, frozen=True, forbid_unknown_fields=True, tag="reject", tag_field="kind"):
    """An utterance outside the grammar: never guessed into a motion."""

    reason: Annotated[str, Meta(max_length=500)]
    suggestions: Annotated[list[Annotated[str, Meta(max_length=200)]], Meta(max_length=10)] = []


CommandSpec = Union[HandCommandSpec, NudgeSpec, StopSpec, ResumeSpec, EStopSpec, ResetSpec, RejectionSpec]


class SpeechCommand(Message, frozen=True, forbid_unknown_fields=True):
    """The parse of one utterance: what it will do (``describe``) or why it was rejected."""

    VERSION: ClassVar[int] = 2
    """2: ``spoken`` and ``confidence`` added (version-1 readers reject them as unknown fields)."""

    text: Annotated[str, Meta(max_length=500)]
    command: CommandSpec
    describe: Annotated[str, Meta(max_length=500)] = ""
    spoken: bool = False
    """True when ``text`` came from the speech recognizer (audio on ``speech/audio``), False when typed."""
    confidence: Annotated[float, Meta(ge=0.0, le=1.0)] = 1.0
    """The recognizer's confidence in ``text`` (1.0 for typed text)."""

    def __post_init__(self) -> None:
        _finite("confidence", self.confidence)


class ServoCommand(Message, frozen=True, forbid_unknown_fields=True):
    """Mode request to the servo, from speech or the console (independent of speech)."""

    action: Literal["stop", "resume", "estop", "reset"]
    reason: Annotated[str, Meta(max_length=200)] = ""


class HandCommand(Message, frozen=True, forbid_unknown_fields=True):
    """Open/close one or both grippers. ``closure`` 0 = fully open, 1 = fully closed."""

    side: Side
    action: HandAction
    closure: Annotated[float, Meta(ge=0.0, le=1.0)] | None = None


# ---------------------------------------------------------------- synchronized task frame

class DescriptorTarget(Struct, frozen=True, forbid_unknown_fields=True):
    """One motion descriptor's target in the human frame (paper Eqs. 1-4)."""

    name: Name
    position: Vec3
    velocity: Vec3
    confidence: Annotated[float, Meta(ge=0.0, le=1.0)] = 1.0

    def __post_init__(self) -> None:
        _finite("position", self.position)
        _finite("velocity", self.velocity)


class NudgeOffset(Struct, frozen=True, forbid_unknown_fields=True):
    """Accumulated speech displacement Δp of one descriptor, robot base frame, metres."""

    descriptor: Name
    offset: Vec3

    def __post_init__(self) -> None:
        _finite("offset", self.offset)


class TaskFrame(Message, frozen=True, forbid_unknown_fields=True):
    """Synchronized multirate streams at one target time (paper Section II-A).

    ``target_ns`` is the monotonic time the frame represents (slightly in the past, so targets
    are interpolated). When ``body_valid``/``head_valid`` is False that part must be held.
    ``selected`` is the descriptor commanded by speech (selection matrix s, Section V).
    """

    target_ns: Annotated[int, Meta(ge=0)]
    body_valid: bool
    head_valid: bool
    descriptors: Annotated[list[DescriptorTarget], Meta(max_length=64)] = []
    head_pan: float = 0.0
    head_tilt: float = 0.0
    head_pan_rate: float = 0.0
    head_tilt_rate: float = 0.0
    nudges: Annotated[list[NudgeOffset], Meta(max_length=64)] = []
    selected: Name | None = None
    extrapolated: bool = False
    frame: Name = "human"

    def __post_init__(self) -> None:
        _unique("descriptors", [d.name for d in self.descriptors])
        _finite("head", [self.head_pan, self.head_tilt, self.head_pan_rate, self.head_tilt_rate])


# ---------------------------------------------------------------- joint space

class JointReference(Message, frozen=True, forbid_unknown_fields=True):
    """Joint reference trajectory point (q_r, q̇_r, q̈_r) from retargeting to the servo."""

    names: NameList
    q: FloatList
    qd: FloatList
    qdd: FloatList

    def __post_init__(self) -> None:
        _same_length(names=self.names, q=self.q, qd=self.qd, qdd=self.qdd)
        _unique("names", self.names)
        _finite("q", self.q)
        _finite("qd", self.qd)
        _finite("qdd", self.qdd)


class JointCommand(Message, frozen=True, forbid_unknown_fields=True):
    """Command to position-controlled joints: position and optional velocity feed-forward."""

    names: NameList
    position: FloatList
    velocity: FloatList | None = None

    def __post_init__(self) -> None:
        _same_length(names=self.names, position=self.position, velocity=self.velocity)
        _unique("names", self.names)
        _finite("position", self.position)
        if self.velocity is not None:
            _finite("velocity", self.velocity)


class JointState(Message, frozen=True, forbid_unknown_fields=True):
    """Measured joint positions, velocities and actuator torques.

    ``sample_ns``: when the joints had this state (monotonic clock of the publisher's host, ns), where
    the publisher knows it better than its publish time ``header.stamp_ns`` (the sim: its simulated
    time on the wall clock; a robot driver: the sensor sample time). A process preempted between
    measuring and publishing otherwise makes the stamps lie about the intervals between states.
    """

    VERSION: ClassVar[int] = 2
    """2: ``sample_ns`` added (version-1 readers reject it as an unknown field)."""

    names: NameList
    q: FloatList
    qd: FloatList
    tau: FloatList
    sample_ns: Annotated[int, Meta(ge=0)] | None = None

    def __post_init__(self) -> None:
        _same_length(names=self.names, q=self.q, qd=self.qd, tau=self.tau)
        _unique("names", self.names)
        _finite("q", self.q)
        _finite("qd", self.qd)
        _finite("tau", self.tau)


class Imu(Message, frozen=True, forbid_unknown_fields=True):
    """An inertial measurement unit's sample: body angular velocity (gyro) and specific force
    (accelerometer: acceleration minus gravity, so +9.81 m/s^2 up at rest), both in the IMU frame.

    ``frame``: the robot link the IMU is fixed to (its frame's axes are the measurement axes).
    ``sample_ns``: as :class:`JointState` (when the sample was taken, monotonic clock of the
    publisher's host). No orientation: the estimate is the consumer's (paper Sec. VII, Fig. 5).
    """

    VERSION: ClassVar[int] = 1

    frame: Annotated[str, Meta(min_length=1, max_length=128)]
    angular_velocity: Vec3
    """rad/s, IMU frame."""
    linear_acceleration: Vec3
    """Specific force, m/s^2, IMU frame."""
    sample_ns: Annotated[int, Meta(ge=0)] | None = None

    def __post_init__(self) -> None:
        _finite("angular_velocity", self.angular_velocity)
        _finite("linear_acceleration", self.linear_acceleration)


# ---------------------------------------------------------------- servo / retarget status

class LoopStats(Struct, frozen=True, forbid_unknown_fields=True):
    """Timing of a fixed-rate loop over a recent window."""

    rate_hz: float
    ticks: Annotated[int, Meta(ge=0)]
    missed: Annotated[int, Meta(ge=0)]
    period_ms_p50: float
    jitter_ms_p50: float
    jitter_ms_p99: float
    compute_ms_p50: float
    compute_ms_p99: float

    def __post_init__(self) -> None:
        _finite("loop", [self.rate_hz, self.period_ms_p50, self.jitter_ms_p50, self.jitter_ms_p99,
                         self.compute_ms_p50, self.compute_ms_p99])


class ServoStatus(Message, frozen=True, forbid_unknown_fields=True):
    """Servo mode and health: tracking | floating | halted | estop (paper Section VII)."""

    mode: ServoMode
    contact: bool
    residual: float
    threshold: float
    reason: Annotated[str, Meta(max_length=200)] = ""
    loop: LoopStats | None = None
    tracking_error_max: float = 0.0

    def __post_init__(self) -> None:
        _finite("residual", [self.residual, self.threshold, self.tracking_error_max])


class RetargetStatus(Message, frozen=True, forbid_unknown_fields=True):
    """Low-rate retargeting diagnostics for the console: nearest pair and active weights."""

    nearest_pair: Annotated[list[Name], Meta(max_length=2)] = []
    nearest_distance: float | None = None
    weight_names: NameList = []
    weights: FloatList = []
    limit_clamps: Annotated[int, Meta(ge=0)] = 0
    collision_guard_acts: Annotated[int, Meta(ge=0)] = 0

    def __post_init__(self) -> None:
        _same_length(weight_names=self.weight_names, weights=self.weights)
        _finite("weights", self.weights)
        if self.nearest_distance is not None:
            _finite("nearest_distance", self.nearest_distance)


# ---------------------------------------------------------------- simulation

class ExternalWrench(Message, frozen=True, forbid_unknown_fields=True):
    """A push on a named robot body for a duration (simulates a person pushing the arm)."""

    body: Name
    force: Vec3
    torque: Vec3 = msgspec.field(default_factory=lambda: [0.0, 0.0, 0.0])
    duration_s: Annotated[float, Meta(gt=0.0, le=10.0)] = 0.5

    def __post_init__(self) -> None:
        _finite("force", self.force)
        _finite("torque", self.torque)


class Contact(Struct, frozen=True, forbid_unknown_fields=True):
    """One contact between a robot body and anything else (ground truth from the sim)."""

    body: Name
    other: Name
    force: Vec3
    position: Vec3

    def __post_init__(self) -> None:
        _finite("force", self.force)
        _finite("position", self.position)


class ObjectPose(Struct, frozen=True, forbid_unknown_fields=True):
    name: Name
    position: Vec3
    quaternion: Quat

    def __post_init__(self) -> None:
        _finite("position", self.position)
        _finite("quaternion", self.quaternion)


class ContactReport(Message, frozen=True, forbid_unknown_fields=True):
    """Sim ground truth at a low rate: contacts on the robot, applied pushes, object poses."""

    contacts: Annotated[list[Contact], Meta(max_length=256)] = []
    applied: Annotated[list[Name], Meta(max_length=64)] = []
    objects: Annotated[list[ObjectPose], Meta(max_length=64)] = []


# ---------------------------------------------------------------- operation and health

class SourceControl(Message, frozen=True, forbid_unknown_fields=True):
    """Choose and start/stop the perception motion source (from the console)."""

    action: Literal["start", "stop"]
    source: Literal["synthetic", "bvh"] = "synthetic"
    item: Annotated[str, Meta(max_length=500)] = ""


class ServiceHealth(Message, frozen=True, forbid_unknown_fields=True):
    """Published by every service at 1 Hz."""

    service: Name
    state: Literal["starting", "ok", "degraded", "error"]
    uptime_s: float
    rates_in: dict[str, float] = {}
    rates_out: dict[str, float] = {}
    counters: dict[str, int] = {}
    loop: LoopStats | None = None
    message: Annotated[str, Meta(max_length=500)] = ""

    def __post_init__(self) -> None:
        _finite("uptime_s", self.uptime_s)
        _finite("rates_in", list(self.rates_in.values()))
        _finite("rates_out", list(self.rates_out.values()))


class AuditEntry(Message, frozen=True, forbid_unknown_fields=True):
    """One operator action in the console and the console's answer (the audit trail).

    ``operator`` is the name the browser gave when it took control (``-`` before that), ``client``
    the browser (viser client id and remote address); ``outcome`` is ``done`` when the command was
    published, ``refused`` when the browser was not in control (or not logged in), ``error`` when
    the command itself was invalid; ``control`` entries record control being taken or released."""

    operator: Annotated[str, Meta(max_length=64)]
    client: Annotated[str, Meta(max_length=128)]
    command: Annotated[str, Meta(max_length=500)]
    outcome: Literal["done", "refused", "error", "control"]
    answer: Annotated[str, Meta(max_length=500)] = ""


MESSAGE_TYPES: tuple[type[Message], ...] = (
    DepthImage, BodyKeypoints, HeadPose, AudioChunk, Utterance, SpeechCommand, ServoCommand, HandCommand, TaskFrame,
    JointReference, JointCommand, JointState, Imu, ServoStatus, RetargetStatus, ExternalWrench,
    ContactReport, SourceControl, ServiceHealth, AuditEntry,
)
"""Every top-level message type, in documentation order."""

BY_NAME: dict[str, type[Message]] = {t.__name__: t for t in MESSAGE_TYPES}

__all__ = [t.__name__ for t in MESSAGE_TYPES] + [
    "Header", "Trace", "Message", "MESSAGE_TYPES", "BY_NAME", "HUMAN_KEYPOINTS", "DescriptorTarget", "NudgeOffset",
    "LoopStats", "Contact", "ObjectPose", "CommandSpec", "HandCommandSpec", "NudgeSpec", "StopSpec",
    "ResumeSpec", "EStopSpec", "ResetSpec", "RejectionSpec", "DepthEncoding", "MAX_IMAGE_SIDE", "msgspec",
    "AUDIO_SAMPLE_RATE", "MAX_AUDIO_CHUNK_SAMPLES",
]
