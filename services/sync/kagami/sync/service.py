"""Kagami sync service: aligns the multirate motion streams into task frames (paper Section II-A).

Subscribes ``human/keypoints`` (BodyKeypoints, ~14 Hz), ``human/head`` (HeadPose, ~20 Hz) and
``speech/command`` (SpeechCommand: nudges; stop / e-stop / reset clear them) and ``servo/command``
(ServoCommand from any source: stop / estop / reset clear the nudges too), and publishes a
TaskFrame on ``sync/frame`` at a fixed rate (default 200 Hz) for the target time ``now - delay``
(with ``--predict``: the body predicted for ``now + lead``, :mod:`.predict`).
The frame's ``header.origin`` is the trace of the newest keypoints it used.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass

from kagami.protocol import BodyKeypoints, HeadPose, ServoCommand, SpeechCommand, TaskFrame
from kagami.runtime import Node, nest, opt, run_service

from .core import Synchronizer, SyncSettings


@dataclass(frozen=True)
class SyncConfig:
    rate_hz: float = opt(200.0, "task frame publication rate (Hz)")
    core: SyncSettings = nest(SyncSettings)
    """The synchronizer's settings, options of the same names (``--delay-s``, ``--buffer-size``, ...)."""


POSITIVE = ("rate_hz", "body_timeout_s", "head_timeout_s", "max_nudge_offset_m")
NOT_NEGATIVE = ("delay_s", "max_extrapolation_s", "clock_tolerance_s", "nudge_ramp_s", "predict_lead_s")


def settings(cfg: SyncConfig) -> SyncSettings:
    """The core's settings, validated (errors name the options)."""
    values = {**vars(cfg.core), "rate_hz": cfg.rate_hz}
    for name in POSITIVE:
        if not values[name] > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {values[name]}")
    for name in NOT_NEGATIVE:
        if values[name] < 0:
            raise ValueError(f"--{name.replace('_', '-')} must not be negative, got {values[name]}")
    if cfg.core.predict:
        try:
            cfg.core.predictor  # noqa: B018 -- validates the --predict-* options
        except ValueError as exc:
            raise ValueError(f"--predict-*: {exc}") from None
    return cfg.core


class SyncService:
    """Wires the synchronizer to the bus: subscribers feed it, the rate loop publishes frames."""

    def __init__(self, node: Node, cfg: SyncConfig) -> None:
        self.core = Synchronizer(settings(cfg))
        self.lock = threading.Lock()
        self.node = node
        self.frames = node.publisher("sync/frame", TaskFrame)
        node.subscribe("human/keypoints", BodyKeypoints, self.on_keypoints)
        node.subscribe("human/head", HeadPose, self.on_head)
        node.subscribe("speech/command", SpeechCommand, self.on_speech)
        node.subscribe("servo/command", ServoCommand, self.on_servo_command)
        node.rate_loop(cfg.rate_hz, self.tick, name="frames")
        node.add_counters(self.counters)

    def on_keypoints(self, msg: BodyKeypoints) -> None:
        recv_mono, recv_wall = time.monotonic_ns(), time.time_ns()
        with self.lock:
            self.core.on_keypoints(msg, recv_mono, recv_wall)

    def on_head(self, msg: HeadPose) -> None:
        recv_mono, recv_wall = time.monotonic_ns(), time.time_ns()
        with self.lock:
            self.core.on_head(msg, recv_mono, recv_wall)

    def on_speech(self, msg: SpeechCommand) -> None:
        with self.lock:
            self.core.on_speech(msg, time.monotonic_ns())

    def on_servo_command(self, msg: ServoCommand) -> None:
        """A stop / e-stop / reset from any source (the console's buttons too) clears the nudges."""
        if msg.action in ("stop", "estop", "reset"):
            with self.lock:
                self.core.clear_nudges(time.monotonic_ns())

    def tick(self, now_ns: int) -> None:
        with self.lock:
            built = self.core.build(now_ns)
        self.frames.put(built.message(self.frames.header(built.origin)))
        self._health_state(built.body is not None, built.head is not None)

    def _health_state(self, body: bool, head: bool) -> None:
        """ServiceHealth says which input stream is missing (the frames still go out, marked invalid)."""
        missing = [name for name, ok in (("keypoints", body), ("head pose", head)) if not ok]
        self.node.message = f"no recent {' or '.join(missing)}: that part of the frame is invalid" if missing else ""
        if self.node.state != "starting":
            self.node.state = "degraded" if missing else "ok"

    def counters(self) -> dict[str, int]:
        with self.lock:
            return self.core.counters()


def setup(node: Node, cfg: SyncConfig) -> SyncService:
    return SyncService(node, cfg)


def main(argv: list[str] | None = None) -> int:
    return run_service("sync", SyncConfig, setup, argv, description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
