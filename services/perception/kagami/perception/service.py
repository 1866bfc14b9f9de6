"""Kagami perception service: the human body keypoint and head pose streams (paper Secs. III, VI).

Publishes ``human/keypoints`` (BodyKeypoints, ~14 Hz) and ``human/head`` (HeadPose, ~20 Hz).
Subscribes ``perception/control`` (SourceControl) so the console can choose the synthetic
demonstrator or a BVH clip and start/stop the body stream. Body and head sources are chosen
independently:

  --body synthetic | bvh:FILE | none | depth | depth:sim:CLIP.bvh | depth:sim:synthetic[:G]
         | depth:rec:DIR | depth:realsense
  --head synthetic | video:FILE | camera:INDEX | none

``--body depth`` detects the body in the depth frames on ``sensor/depth`` (any camera, any
program); with ``depth:sim:…``, ``depth:rec:…`` or ``depth:realsense`` the service runs that camera
itself in a thread, publishes its frames on ``sensor/depth`` and detects them (paper Section III).
Detection runs in its own loop at ``--body-rate-hz`` on the newest frame (older ones are dropped
and counted) and publishes ``human/keypoints`` (human frame) and ``perception/depth/keypoints``
(the camera's optical frame).

Positional words are a shorthand: ``bvh FILE`` sets the body source, ``video FILE`` and
``camera INDEX`` the head source, ``synthetic`` both (e.g. ``python -m kagami.perception bvh
clip.bvh --fps 60``).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from kagami.protocol import BodyKeypoints, DepthImage, HeadPose, SourceControl
from kagami.runtime import EXIT_USAGE, Node, nest, opt, run_service

from . import bvh
from .depthbody import DepthBodyStream, DepthMount, LatestFrame
from .depthmsg import camera_messages
from .depthframe import CameraFrame
from .depthsources import FrameSource, SimCamera, SourceUnavailable, open_source, parse_depth_spec, sim_skeleton
from .face import TrackerConfig
from .headpose import AngleConfig
from .headsource import make_head_source
from .sensor import SensorParams
from .sources import BodyPlayer, bvh_body, parse_source, resolve_clip, synthetic_body

_DEV_CLIP_DIR = Path(__file__).resolve().parents[4].parent / "shared" / "data" / "mocap"


@dataclass(frozen=True)
class PerceptionConfig:
    body: str = opt("synthetic", "body source: synthetic | bvh:FILE | none | depth | depth:sim:CLIP.bvh | "
                                 "depth:sim:synthetic[:G] | depth:rec:DIR | depth:realsense")
    head: str = opt("synthetic", "head source: synthetic | video:FILE | camera:INDEX | none")
    body_rate_hz: float = opt(14.0, "BodyKeypoints rate (paper: about 14 Hz)")
    head_rate_hz: float = opt(20.0, "HeadPose rate (paper: about 20 Hz)")
    fps: float | None = opt(None, "BVH frame-rate override (the CMU clip's 120 fps header plays ~2x fast: use 60)")
    loop: bool = opt(True, "loop BVH clips and video files (false: play once, then publish nothing)")
    anchor: Literal["first", "follow"] = opt("first", "BVH human-frame origin: fixed at the first frame, "
                                                      "or following the feet every frame")
    gesture: str = opt("", "synthetic: repeat one gesture (idle, wave, reach_forward, raise_both, point, "
                           "clap); empty cycles through all")
    autostart: bool = opt(True, "publish the body stream from the start (false: wait for a start request)")
    clip_dir: str = opt("", "directory of BVH clips the console may request (default: the --body clip's "
                            "directory, else ../shared/data/mocap of a development checkout)")
    sensor: SensorParams = nest(SensorParams)
    """The sensor model's parameters, options of the same names (``--noise-m``, ``--seed``, ...)."""
    angles: AngleConfig = nest(AngleConfig)
    """Box displacement to angles, options of the same names (``--focal-px``, ``--pan-sign``, ...)."""
    face_smoothing: float = opt(TrackerConfig.smoothing, "face box smoothing: weight of each new detection (1 = none)")
    face_hold_frames: int = opt(TrackerConfig.hold_frames, "frames without a face bridged before the face is reported "
                                                           "lost")
    face_lose_frames: int = opt(TrackerConfig.lose_frames, "frames without a face before the tracked person is "
                                                           "forgotten")
    control_max_age_s: float = opt(5.0, "ignore SourceControl requests older than this (wall clock; 0: never)")
    depth: DepthMount = nest(DepthMount)
    """The depth body stream (``--body depth…``): camera pose, stale-frame age, built-in simulated camera."""


def _clip_dir(cfg: PerceptionConfig) -> str:
    if cfg.clip_dir:
        return cfg.clip_dir
    body = parse_source(cfg.body, "body")
    if body.kind == "bvh":
        return str(Path(body.arg).resolve().parent)
    clip = body.arg.partition(":")[2] if body.kind == "depth" and body.arg.startswith("sim:") else ""
    if clip and not clip.startswith("synthetic"):
        return str(Path(clip).resolve().parent)
    return str(_DEV_CLIP_DIR) if _DEV_CLIP_DIR.is_dir() else ""


class PerceptionService:
    """Wires the body player and the head source to Zenoh."""

    def __init__(self, node: Node, cfg: PerceptionConfig) -> None:
        for name in ("body_rate_hz", "head_rate_hz"):
            if not getattr(cfg, name) > 0:
                raise ValueError(f"--{name.replace('_', '-')} must be positive")
        self.node = node
        self.cfg = cfg
        self.clip_dir = _clip_dir(cfg)
        body_spec = parse_source(cfg.body, "body")
        head_spec = parse_source(cfg.head, "head")
        if body_spec.kind == "bvh":
            source = bvh_body(body_spec.arg, fps=cfg.fps, loop=cfg.loop, anchor=cfg.anchor)
        elif body_spec.kind == "synthetic":
            source = synthetic_body(cfg.gesture)
        else:
            source = None
        self.player = BodyPlayer(source, cfg.sensor, running=cfg.autostart and body_spec.kind != "depth")
        self.depth: DepthBodyStream | None = None
        self.camera: FrameSource | None = None
        self._camera_thread: threading.Thread | None = None
        if body_spec.kind == "depth":
            self._setup_depth(body_spec.arg)
        self.head = make_head_source(head_spec, angles=cfg.angles,
                                     tracker_config=self._tracker_config(head_spec.kind), loop=cfg.loop)
        self._head_t0: float | None = None
        self._head_done = False
        self._head_tracked: bool | None = None
        self._last_control: dict[str, int] = {}
        self._control_lock = threading.Lock()
        self.counts = {"body_frames": 0, "head_frames": 0, "head_untracked": 0, "control_rejected": 0,
                       "control_stale": 0}
        self.keypoints = node.publisher("human/keypoints", BodyKeypoints)
        self.head_pub = node.publisher("human/head", HeadPose)
        node.subscribe("perception/control", SourceControl, self.on_control)
        node.add_counters(self.counters)
        node.rate_loop(cfg.body_rate_hz, self.depth_tick if self.depth else self.body_tick, name="body")
        if self.head is not None:
            node.rate_loop(cfg.head_rate_hz, self.head_tick, name="head")
        self._status()
        if self._camera_thread is not None:
            self._camera_thread.start()
        node.log.info(f"body {self.depth_name if self.depth else self.player.source_name} at {cfg.body_rate_hz:g} Hz"
                      f"{'' if self.player.running or self.depth else ' (waiting for start)'}, head "
                      f"{self.head.name if self.head else 'none'} at {cfg.head_rate_hz:g} Hz; "
                      f"clips from {self.clip_dir or '(none)'}")

    # -------------------------------------------------------------- depth body stream
    def _setup_depth(self, arg: str) -> None:
        """``--body depth[:ARG]``: the detector's stream, its publishers and its frames' way in (a
        built-in camera's thread is started at the end of set-up)."""
        cfg, node = self.cfg, self.node
        spec = parse_depth_spec(arg)
        if spec.kind == "sim":
            os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is first imported: headless rendering
        try:
            self.camera = open_source(spec, rate_hz=cfg.depth.depth_sim_rate_hz, fps=cfg.fps,
                                      noise=cfg.depth.depth_noise, seed=cfg.sensor.seed, loop=cfg.loop)
        except SourceUnavailable as exc:
            raise ValueError(str(exc)) from None
        self.depth_name = str(spec)
        self.depth = DepthBodyStream(cfg.depth)
        self.inbox = LatestFrame()
        self.depth_keypoints = node.publisher("perception/depth/keypoints", BodyKeypoints)
        self.depth_source_errors = 0
        if self.camera is None:
            node.subscribe("sensor/depth", DepthImage, self.inbox.put)
            return
        self.images = node.publisher("sensor/depth", DepthImage)
        self.truths = node.publisher("sensor/depth/truth", BodyKeypoints)
        self._camera_thread = threading.Thread(target=self._run_camera, name="depth-camera", daemon=True)

    def _run_camera(self) -> None:
        try:
            self.camera.run(self.node.stop, self.on_camera_frame)  # type: ignore[union-attr]
            if not self.node.stop.is_set():
                self.depth.reason = f"{self.depth_name} ended"  # type: ignore[union-attr]
        except Exception as exc:  # noqa: BLE001 - a failing camera must not kill the service
            self.depth_source_errors += 1
            self.depth.reason = f"{self.depth_name} failed: {exc}"  # type: ignore[union-attr]
            self.node.log.error(self.depth.reason, exc_info=True)  # type: ignore[union-attr]
        self._status()

    def on_camera_frame(self, frame: CameraFrame) -> None:
        """A built-in camera's frame: on the bus (``sensor/depth``, truth beside it) and to the detector."""
        image, truth = camera_messages(frame, self.images.header())
        self.images.put(image)
        if truth is not None:
            self.truths.put(truth)
        self.inbox.put(image)

    def depth_tick(self, _now_ns: int) -> None:
        """Detect the newest depth frame (if one came since the last tick) and publish its keypoints."""
        msg = self.inbox.take()
        if msg is None or self.depth is None:
            return
        before = self.depth.reason
        out = self.depth.process(msg, time.time_ns())
        if self.depth.reason != before:
            if self.depth.reason:
                self.node.log.info(f"depth: {self.depth.reason}")
            self._status()
        if out is None:
            return
        origin = msg.header.trace()
        names, conf = list(out.names), out.confidence.tolist()
        self.depth_keypoints.put(BodyKeypoints(header=self.depth_keypoints.header(origin), names=names,
                                               points=out.camera.tolist(), confidence=conf, frame=msg.frame))
        self.keypoints.put(BodyKeypoints(header=self.keypoints.header(origin), names=names,
                                         points=out.human.tolist(), confidence=conf))
        self.counts["body_frames"] += 1

    def _tracker_config(self, kind: str) -> TrackerConfig | None:
        if kind not in ("video", "camera"):
            return None
        return TrackerConfig(smoothing=self.cfg.face_smoothing, hold_frames=self.cfg.face_hold_frames,
                             lose_frames=self.cfg.face_lose_frames)

    # -------------------------------------------------------------- health
    def counters(self) -> dict[str, int]:
        out = dict(self.counts)
        out["sensor_frames_dropped"] = self.player.sensor.frames_dropped
        out["sensor_points_dropped"] = self.player.sensor.points_dropped
        out["source_switches"] = self.player.switches
        if self.depth is not None:
            out.update(self.depth.counts)
            out["depth_frames_received"] = self.inbox.received
            out["depth_frames_dropped"] = self.inbox.dropped
            out["depth_source_errors"] = self.depth_source_errors
        tracker = getattr(self.head, "tracker", None)
        if tracker is not None:
            out["face_acquisitions"] = tracker.acquisitions
        return out

    def _status(self) -> None:
        parts = [f"body {self.player.source_name} {'playing' if self.player.running else 'stopped'}"]
        if self.player.finished:
            parts[0] = f"body {self.player.source_name} finished"
        if self.depth is not None:
            parts[0] = f"body {self.depth_name}: {self.depth.reason or 'person detected'}"
        if self.head is not None:
            parts.append(f"head {self.head.name} " + ("ended" if self._head_done else
                                                      "tracked" if self._head_tracked is not False else "face lost"))
        self.node.message = "; ".join(parts)[:500]
        lost = self.depth is not None and bool(self.depth.reason)
        self.node.state = "degraded" if (self._head_tracked is False or self._head_done or lost) else "ok"

    # -------------------------------------------------------------- body stream
    def body_tick(self, now_ns: int) -> None:
        if not self.player.started and not self.keypoints.matched():
            return  # a clip's clock starts when someone listens, so its beginning is not lost
        was_running = self.player.running
        reading = self.player.tick(now_ns / 1e9)
        if reading is None:
            if was_running and self.player.finished:
                self.node.log.info(f"body source {self.player.source_name} finished")
                self._status()
            return
        self.keypoints.put(BodyKeypoints(header=self.keypoints.header(), names=list(bvh.DESCRIPTORS),
                                         points=reading.points.tolist(), confidence=reading.confidence.tolist()))
        self.counts["body_frames"] += 1

    # -------------------------------------------------------------- head stream
    def head_tick(self, now_ns: int) -> None:
        if self.head is None or self._head_done:
            return
        if self._head_t0 is None:
            self._head_t0 = now_ns / 1e9
        sample = self.head.sample(now_ns / 1e9 - self._head_t0)
        if sample is None:
            if getattr(getattr(self.head, "frames", None), "ended", False):
                self._head_done = True
                self.node.log.info(f"head source {self.head.name} ended")
                self._status()
            return
        self.head_pub.put(HeadPose(header=self.head_pub.header(), pan=sample.pan, tilt=sample.tilt,
                                   tracked=sample.tracked))
        self.counts["head_frames"] += 1
        if not sample.tracked:
            self.counts["head_untracked"] += 1
        if sample.tracked != self._head_tracked:
            self._head_tracked = sample.tracked
            self.node.log.info(f"face {'tracked' if sample.tracked else 'lost'}")
            self._status()

    # -------------------------------------------------------------- control
    def _reject(self, counter: str, why: str) -> None:
        self.counts[counter] += 1
        self.node.log.warning(f"source control rejected: {why}")
        self.node.message = f"source control rejected: {why}"[:500]

    def on_control(self, msg: SourceControl) -> None:
        h = msg.header
        age = (time.time_ns() - h.wall_ns) / 1e9
        with self._control_lock:
            if self.cfg.control_max_age_s > 0 and age > self.cfg.control_max_age_s:
                return self._reject("control_stale", f"request is {age:.1f} s old")
            last = self._last_control.get(h.source)
            if last is not None and h.seq <= last:
                return self._reject("control_stale", f"out of order (seq {h.seq} after {last})")
            self._last_control[h.source] = h.seq
            if self.depth is not None:
                return self._depth_control(msg)
            if msg.action == "stop":
                self.player.stop()
                self.node.log.info("body stream stopped by request")
            elif msg.source == "synthetic":
                try:
                    self.player.start(synthetic_body(msg.item))
                except ValueError as exc:
                    return self._reject("control_rejected", str(exc))
                self.node.log.info(f"body stream started: {self.player.source_name}")
            else:
                try:
                    if msg.item:
                        path, fps = resolve_clip(msg.item, self.clip_dir)
                        source = bvh_body(path, fps=fps if fps is not None else self.cfg.fps, loop=self.cfg.loop,
                                          anchor=self.cfg.anchor)
                        self.player.start(source)
                    elif self.player.source_name.startswith("bvh:"):
                        self.player.start()
                    else:
                        raise ValueError("a bvh start request needs an item (clip name under the clip directory)")
                except (OSError, ValueError) as exc:
                    return self._reject("control_rejected", str(exc))
                self.node.log.info(f"body stream started: {self.player.source_name}")
            self._status()
        return None

    def _depth_control(self, msg: SourceControl) -> None:
        """With the simulated camera, a start request poses its person from that clip or gesture;
        every other request is rejected (the body comes from a camera; ``--body`` chooses it)."""
        if not isinstance(self.camera, SimCamera) or msg.action != "start":
            return self._reject("control_rejected", f"the body comes from {self.depth_name} (--body); only a "
                                                    "start request re-poses a simulated camera's person")
        try:
            if msg.source == "synthetic":
                synthetic_body(msg.item)  # ValueError for an unknown gesture
                spec = f"synthetic:{msg.item}" if msg.item else "synthetic"
                skeleton = sim_skeleton(spec)
            else:
                path, fps = resolve_clip(msg.item, self.clip_dir)
                spec = path.name
                skeleton = sim_skeleton(str(path), fps if fps is not None else self.cfg.fps)
        except (OSError, ValueError) as exc:
            return self._reject("control_rejected", str(exc))
        self.camera.switch(skeleton, f"sim:{spec}")
        self.depth_name = f"depth:sim:{spec}"
        self.node.log.info(f"simulated depth camera now shows {spec}")
        self._status()
        return None

    def close(self) -> None:
        """Release the camera or video once the loops using it have stopped (stop is already set)."""
        for loop in self.node.loops:
            loop.join(timeout=2.0)
        if self._camera_thread is not None:
            self._camera_thread.join(timeout=5.0)
        if self.head is not None:
            self.head.close()


def setup(node: Node, cfg: PerceptionConfig) -> PerceptionService:
    return PerceptionService(node, cfg)


def expand_positional(argv: list[str]) -> list[str]:
    """Source words (``bvh FILE``, ``video FILE``, ``camera INDEX``, ``synthetic``) -> flags.

    Every option of the service takes one value, so a word that is neither an option nor an
    option's value is a source word, wherever it stands.
    """
    out: list[str] = []
    words: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok.startswith("-"):
            takes_value = tok not in ("-h", "--help") and "=" not in tok
            out += argv[i:i + 2] if takes_value else [tok]
            i += 2 if takes_value else 1
            continue
        if tok == "synthetic":
            words += ["--body", "synthetic", "--head", "synthetic"]
            i += 1
        elif tok in ("bvh", "video", "camera") and i + 1 < len(argv):
            words += ["--body" if tok == "bvh" else "--head", f"{tok}:{argv[i + 1]}"]
            i += 2
        else:
            raise ValueError(f"unknown source word {tok!r} "
                             "(use: bvh FILE | video FILE | camera INDEX | synthetic, or --body/--head)")
    return out + words


def main(argv: list[str] | None = None) -> int:
    try:
        args = expand_positional(list(sys.argv[1:] if argv is None else argv))
    except ValueError as exc:
        print(f"kagami-perception: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return run_service("perception", PerceptionConfig, setup, args, description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
