"""The synchronizer (paper Section II-A): multirate motion streams in, one task frame per tick.

Buffers BodyKeypoints (~14 Hz), HeadPose (~20 Hz) and speech nudges (asynchronous), each mapped
to the local clock, and builds a TaskFrame for the target time ``now - delay`` (slightly in the
past, so targets are interpolated rather than extrapolated; with ``--predict``, the body part is
predicted for ``now + lead`` by :mod:`.predict`), with desired velocities v_d from
the interpolant, validity flags per stream, accumulated nudges and the speech selection.
No Zenoh here: the service feeds messages and receive times in and publishes what comes out.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from kagami.protocol import (BodyKeypoints, DescriptorTarget, EStopSpec, Header, HeadPose, NudgeOffset, NudgeSpec,
                             ResetSpec, SpeechCommand, StopSpec, TaskFrame, Trace)

from .clock import ClockMode
from .interpolate import Interpolated
from .nudges import NudgeAccumulator
from .predict import PredictSettings
from .stream import Stream, StreamSettings

MAX_DESCRIPTORS = 64
"""TaskFrame carries at most this many descriptors."""


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


@dataclass(frozen=True)
class SyncSettings:
    """Everything the synchronizer needs, in seconds and metres (its ``*_ns`` properties: the same
    durations in nanoseconds, the unit it computes in). Each is also an option of the sync service,
    same name and help (``--delay-s``, ``KAGAMI_SYNC_DELAY_S``): the service config nests this one."""

    delay_s: float = field(default=0.1, metadata={
        "help": "target time = now - delay: how far in the past frames are built (s)"})
    max_extrapolation_s: float = field(default=0.1, metadata={
        "help": "longest extrapolation past the newest sample before holding (s)"})
    body_timeout_s: float = field(default=0.5, metadata={
        "help": "keypoints older than this mark the body part invalid (s)"})
    head_timeout_s: float = field(default=0.5, metadata={
        "help": "head poses older than this mark the head part invalid (s)"})
    buffer_size: int = field(default=32, metadata={
        "help": "samples kept per stream"})
    clock: ClockMode = field(default="auto", metadata={
        "help": "how source stamps map to this host's clock: auto (same host: stamps, else measured offset), "
                "source, receive or offset"})
    clock_tolerance_s: float = field(default=0.005, metadata={
        "help": "same-host detection and future-stamp tolerance (s)"})
    nudge_ramp_s: float = field(default=0.3, metadata={
        "help": "a nudge's offset change is ramped over this time (s, 0: step)"})
    max_nudge_offset_m: float = field(default=0.3, metadata={
        "help": "longest accumulated nudge offset per descriptor (m)"})
    nudge_descriptors: tuple[str, ...] = field(default=("left_wrist", "right_wrist"), metadata={
        "help": "descriptors speech may nudge"})
    predict: bool = field(default=False, metadata={
        "help": "build the body part for now + predict-lead by a per-keypoint polynomial fit (bounded; "
                "falls back to now - delay on irregular streams) instead of interpolating at now - delay"})
    predict_lead_s: float = field(default=0.0, metadata={
        "help": "with --predict: target time = now + lead (s; > 0 cancels part of the downstream delay)"})
    predict_horizon_s: float = field(default=0.15, metadata={
        "help": "with --predict: longest prediction past the newest sample before holding (s)"})
    predict_max_speed_mps: float = field(default=2.0, metadata={
        "help": "with --predict: bound on a predicted keypoint's speed and on its displacement per second "
                "ahead (m/s)"})
    predict_samples: int = field(default=4, metadata={
        "help": "with --predict: samples in the fit"})
    predict_order: int = field(default=2, metadata={
        "help": "with --predict: degree of the fit (2: constant acceleration, 1: constant velocity)"})
    predict_blend_s: float = field(default=0.03, metadata={
        "help": "with --predict: a new sample's fit is cross-faded in over this time (s; 0: switched at once)"})
    predict_max_gap_s: float = field(default=0.12, metadata={
        "help": "with --predict: fall back to now - delay while an interval between the fitted samples "
                "exceeds this (s; a lost frame at 14 Hz)"})

    @property
    def predictor(self) -> PredictSettings | None:
        """The predictor's settings, None when prediction is off."""
        if not self.predict:
            return None
        return PredictSettings(horizon_s=self.predict_horizon_s, max_speed_mps=self.predict_max_speed_mps,
                               samples=self.predict_samples, order=self.predict_order,
                               max_gap_s=self.predict_max_gap_s, blend_s=self.predict_blend_s)

    @property
    def delay_ns(self) -> int:
        return _ns(self.delay_s)

    @property
    def max_extrapolation_ns(self) -> int:
        return _ns(self.max_extrapolation_s)

    @property
    def body_timeout_ns(self) -> int:
        return _ns(self.body_timeout_s)

    @property
    def head_timeout_ns(self) -> int:
        return _ns(self.head_timeout_s)

    @property
    def clock_tolerance_ns(self) -> int:
        return _ns(self.clock_tolerance_s)

    @property
    def nudge_ramp_ns(self) -> int:
        return _ns(self.nudge_ramp_s)


@dataclass(frozen=True)
class BuiltFrame:
    """A task frame without its header, and the trace of the newest input it used."""

    target_ns: int
    origin: Trace | None
    body: Interpolated | None
    head: Interpolated | None
    nudges: list[tuple[str, np.ndarray]] = field(default_factory=list)
    selected: str | None = None
    frame: str = "human"

    @property
    def extrapolated(self) -> bool:
        return bool((self.body and self.body.extrapolated) or (self.head and self.head.extrapolated))

    def message(self, header: Header) -> TaskFrame:
        """The TaskFrame (rows that are not finite, i.e. missing at the bracket, are omitted)."""
        descriptors = []
        if self.body is not None:
            b = self.body
            for i, name in enumerate(b.names[:MAX_DESCRIPTORS]):
                p, v = b.values[i], b.rates[i]
                if np.isfinite(p).all() and np.isfinite(v).all():
                    c = float(np.clip(b.weights[i], 0.0, 1.0)) if np.isfinite(b.weights[i]) else 0.0
                    descriptors.append(DescriptorTarget(name=name, position=p.tolist(), velocity=v.tolist(), confidence=c))
        pan = tilt = pan_rate = tilt_rate = 0.0
        if self.head is not None:
            pan, tilt = (float(x) for x in self.head.values[0])
            pan_rate, tilt_rate = (float(x) for x in self.head.rates[0])
        return TaskFrame(header=header, target_ns=self.target_ns, body_valid=self.body is not None,
                         head_valid=self.head is not None, descriptors=descriptors, head_pan=pan, head_tilt=tilt,
                         head_pan_rate=pan_rate, head_tilt_rate=tilt_rate,
                         nudges=[NudgeOffset(descriptor=d, offset=o.tolist()) for d, o in self.nudges],
                         selected=self.selected, extrapolated=self.extrapolated, frame=self.frame)


class Synchronizer:
    """Streams + nudges -> frames. Not thread-safe: the service serializes calls."""

    def __init__(self, s: SyncSettings) -> None:
        if s.delay_ns < 0 or s.max_extrapolation_ns < 0:
            raise ValueError("delay and extrapolation limit must not be negative")
        self.settings = s
        self.delay_ns = s.delay_ns
        if s.predict_lead_s < 0:
            raise ValueError("the prediction lead must not be negative")
        self.predictor = s.predictor
        self.lead_ns = _ns(s.predict_lead_s)
        self.body = Stream(StreamSettings("body", s.body_timeout_ns, s.max_extrapolation_ns, s.buffer_size, s.clock,
                                          s.clock_tolerance_ns))
        self.head = Stream(StreamSettings("head", s.head_timeout_ns, s.max_extrapolation_ns, s.buffer_size, s.clock,
                                          s.clock_tolerance_ns))
        self.nudges = NudgeAccumulator(s.nudge_ramp_ns, s.max_nudge_offset_m)
        self._speech_seen: deque[tuple[str, int]] = deque(maxlen=128)
        self._frame_name = "human"
        self.counts: Counter[str] = Counter()

    def on_keypoints(self, msg: BodyKeypoints, recv_mono_ns: int, recv_wall_ns: int) -> str:
        h = msg.header
        names = tuple(msg.names)
        if len(names) > MAX_DESCRIPTORS:
            self.counts["descriptors_truncated"] += 1
        verdict = self.body.offer(h.source, h.seq, h.stamp_ns, h.wall_ns, recv_mono_ns, recv_wall_ns, names,
                                  np.asarray(msg.points, float).reshape(len(names), 3),
                                  np.asarray(msg.confidence, float), tag=h.trace())
        if verdict in ("first", "new", "restart"):
            self._frame_name = msg.frame
        return verdict

    def on_head(self, msg: HeadPose, recv_mono_ns: int, recv_wall_ns: int) -> str:
        h = msg.header
        verdict = self.head.offer(h.source, h.seq, h.stamp_ns, h.wall_ns, recv_mono_ns, recv_wall_ns, ("head",),
                                  np.array([[msg.pan, msg.tilt]]), np.ones(1), tag=h.trace())
        if not msg.tracked and verdict in ("first", "new", "restart"):
            self.head.invalidate()  # the face is lost: its angles must not drive motion
            return "untracked"
        return verdict

    def on_speech(self, msg: SpeechCommand, recv_mono_ns: int) -> str:
        """Apply a nudge, or clear nudges on stop / e-stop / reset. Returns what was done."""
        ident = (msg.header.source, msg.header.seq)
        if ident in self._speech_seen:  # a duplicated nudge must not move twice
            self.counts["speech_duplicate"] += 1
            return "duplicate"
        self._speech_seen.append(ident)
        cmd = msg.command
        if isinstance(cmd, NudgeSpec):
            if cmd.descriptor not in self.settings.nudge_descriptors:
                self.counts["nudge_unknown_descriptor"] += 1
                return "unknown_descriptor"
            self.nudges.add(cmd.descriptor, np.asarray(cmd.displacement, float), recv_mono_ns)
            self.counts["nudges_applied"] += 1
            return "nudge"
        if isinstance(cmd, (StopSpec, EStopSpec, ResetSpec)):
            self.nudges.clear(recv_mono_ns)
            self.counts["nudges_cleared"] += 1
            return "cleared"
        return "ignored"

    def clear_nudges(self, now_ns: int) -> None:
        """Stop / e-stop / reset from any source (e.g. the console's servo command)."""
        self.nudges.clear(now_ns)
        self.counts["nudges_cleared"] += 1

    def build(self, now_ns: int) -> BuiltFrame:
        """The frame for target time ``now - delay`` (with prediction: ``now + lead``, the body
        predicted, or interpolated at ``now - delay`` while its stream is irregular)."""
        if self.predictor is None:
            target = max(now_ns - self.delay_ns, 0)
            body = self.body.at(target, now_ns)
        else:
            target = now_ns + self.lead_ns
            body = self.body.predicted(target, now_ns, self.predictor, max(now_ns - self.delay_ns, 0))
        head = self.head.at(target, now_ns)
        origin = body.newest.tag if body is not None else head.newest.tag if head is not None else None
        frame = BuiltFrame(target_ns=target, origin=origin, body=body, head=head, nudges=self.nudges.offsets(now_ns),
                           selected=self.nudges.selected, frame=self._frame_name)
        self.counts["frames"] += 1
        self.counts["frames_body_invalid"] += body is None
        self.counts["frames_head_invalid"] += head is None
        self.counts["frames_extrapolated"] += frame.extrapolated
        return frame

    def counters(self) -> dict[str, int]:
        out = dict(self.counts)
        out.update(self.body.counters())
        out.update(self.head.counters())
        out["nudges_clamped"] = self.nudges.clamped
        return out
