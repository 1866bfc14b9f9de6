"""Kagami sim service: MuJoCo plays the position-controlled humanoid (issue 4).

Subscribes to joint commands, hand commands and external pushes; steps the physics at 1 kHz with
one position control unit per joint, paced to real time (or ``--speed``); publishes the joint state
at 200 Hz and ground-truth contacts at 20 Hz. The per-tick logic is :mod:`kagami.sim.core`; this
module wires it to the bus (and renders camera images on their own loop). See services/sim/README.md.
"""

from __future__ import annotations

import os
import sys
import threading
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path

from .camera import VIEWS, Camera, write_png  # first: sets MUJOCO_GL=egl (if unset) before MuJoCo loads

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from kagami.protocol import ContactReport, ExternalWrench, HandCommand, Imu, JointCommand, JointState
from kagami.runtime import Node, nest, opt, profile_opt, run_service
from kagami.runtime.priority import favour_process

from .core import Input, SimCore, SimSettings, Snapshot
from .imu import ImuNoise
from .model import BASES, build_model

INBOX = 1000
"""Inputs queued between two ticks (beyond, the oldest are dropped and counted)."""


@dataclass(frozen=True)
class SimConfig:
    profile: str = profile_opt("robot profile: a name (talos, g1) or a path to a profile .toml")
    physics_hz: float = opt(1000.0, "physics rate (1 / MuJoCo timestep), Hz")
    core: SimSettings = nest(SimSettings)
    """The core's settings, options of the same names (``--speed``, ``--state-hz``, ...)."""
    base: str = opt("fixed", "robot base: fixed (pelvis welded, legs locked) or floating (free joint, legs "
                             "driven by units, feet on a floor, torso IMU on robot/imu)")
    imu: ImuNoise = nest(ImuNoise)
    """The torso IMU's error model (``--gyro-density``, ..., ``--imu-seed``; floating base)."""
    scene: bool = opt(False, "add the table, graspable objects and bin of the paper's first experiment")
    self_collision: bool = opt(True, "simulate the profile's self-collision pairs")
    passive: bool = opt(True, "keep the URDF's joint damping and friction (the physical joint)")
    camera_hz: float = opt(0.0, "render RGB + depth images at this rate into --camera-dir (0 = off)")
    camera_dir: str = opt("", "folder for rendered images: <view>_rgb.png, <view>_depth.npy (metres), "
                              "replaced atomically")
    camera_views: tuple[str, ...] = opt(("head",), "views to render: head, overview")
    camera_width: int = opt(320, "rendered image width, pixels")
    camera_height: int = opt(240, "rendered image height, pixels")


def settings(cfg: SimConfig) -> SimSettings:
    """Service options -> core settings (validated)."""
    if not cfg.physics_hz > 0:
        raise ValueError("rates must be positive")
    if cfg.base not in BASES:
        raise ValueError(f"--base must be one of {', '.join(BASES)}, got {cfg.base!r}")
    s = replace(cfg.core, snapshots=cfg.camera_hz > 0, imu=cfg.imu)
    if s.state_hz > cfg.physics_hz:
        raise ValueError("--state-hz cannot exceed --physics-hz")
    return s


class SimService:
    """Wiring of :class:`SimCore` to the bus: handlers queue inputs, the rate loop runs the tick
    (one loop thread owns the simulation), a second loop renders the camera images."""

    def __init__(self, node: Node, cfg: SimConfig) -> None:
        core_settings = settings(cfg)
        from kagami.robot import ProfileError, load_profile

        try:
            profile = load_profile(cfg.profile)
        except ProfileError as exc:
            raise ValueError(str(exc)) from None
        self.node = node
        self.cfg = cfg
        self.sim_model = build_model(profile, scene=cfg.scene, timestep=1.0 / cfg.physics_hz,
                                     passive=cfg.passive, self_collision=cfg.self_collision, base=cfg.base)
        self.core = SimCore(self.sim_model, core_settings)
        self.inbox: deque[Input] = deque(maxlen=INBOX)
        self.state_pub = node.publisher("robot/state", JointState)
        self.contacts_pub = node.publisher("sim/contacts", ContactReport, express=False)
        self.imu_pub = node.publisher("robot/imu", Imu) if self.sim_model.imu is not None else None
        node.subscribe("robot/command", JointCommand, self._enqueue)
        node.subscribe("robot/hands", HandCommand, self._enqueue)
        node.subscribe("sim/wrench", ExternalWrench, self._enqueue)
        node.add_counters(self.counters)
        node.rate_loop(cfg.core.state_hz, self.tick, name="sim")
        self.camera_frames = 0
        self._snapshot: Snapshot | None = None
        self._snap_lock = threading.Lock()
        if cfg.camera_hz > 0:
            self._setup_camera(cfg)
        node.log.info("model ready", extra={"profile": profile.name, "joints": len(self.core.names),
                                            "self_pairs": len(self.sim_model.self_pairs),
                                            "scene": cfg.scene, "speed": cfg.core.speed,
                                            "base": cfg.base})

    # -------------------------------------------------------------- camera (its own loop thread)
    def _setup_camera(self, cfg: SimConfig) -> None:
        if not cfg.camera_dir:
            raise ValueError("--camera-hz needs --camera-dir (where to write the images)")
        unknown = [v for v in cfg.camera_views if v not in VIEWS]
        if unknown or not cfg.camera_views:
            raise ValueError(f"unknown camera views {unknown}; views: {', '.join(VIEWS)}")
        self.camera_dir = Path(cfg.camera_dir)
        self.camera_dir.mkdir(parents=True, exist_ok=True)
        self._camera: Camera | None = None
        self._camera_data = mujoco.MjData(self.sim_model.model)
        self._camera_failed = False
        self.node.rate_loop(cfg.camera_hz, self._render_tick, name="camera")

    def _render_tick(self, _now_ns: int) -> None:
        with self._snap_lock:
            snap = self._snapshot
        if snap is None or self._camera_failed:
            return
        data = self._camera_data
        data.qpos[:], data.qvel[:], data.time = snap.qpos, snap.qvel, snap.time
        mujoco.mj_forward(self.sim_model.model, data)
        try:
            if self._camera is None:  # the GL context belongs to this thread
                self._camera = Camera(self.sim_model, self.cfg.camera_width, self.cfg.camera_height)
            for view in self.cfg.camera_views:
                frame = self._camera.render(data, view)
                self._write_atomically(f"{view}_rgb.png", lambda p, f=frame: write_png(p, f.rgb))
                self._write_atomically(f"{view}_depth.npy", lambda p, f=frame: np.save(p, f.depth))
        except Exception as exc:  # noqa: BLE001 - no GL backend: stop rendering, keep simulating
            self._camera_failed = True
            self.node.count_error("camera_errors", "camera", exc)
            self.node.log.error(f"camera disabled: {exc} (set MUJOCO_GL=egl or osmesa)")
            return
        self.camera_frames += 1

    def _write_atomically(self, name: str, write) -> None:  # noqa: ANN001 - write(path)
        tmp = self.camera_dir / f".{name}.tmp{Path(name).suffix}"
        write(tmp)
        os.replace(tmp, self.camera_dir / name)

    # -------------------------------------------------------------- input (Zenoh threads)
    def _enqueue(self, msg: Input) -> None:
        if len(self.inbox) == self.inbox.maxlen:
            self.node.metrics.count("inbox_overflow")
        self.inbox.append(msg)

    # -------------------------------------------------------------- the loop (one thread)
    def tick(self, now_ns: int) -> None:
        while self.inbox:
            rejected = self.core.handle(self.inbox.popleft(), now_ns)
            if rejected is not None:  # counted by the core; count_error adds the per-topic count and the log
                self.node.count_error(rejected.counter, rejected.topic, rejected.error)
        out = self.core.tick(now_ns)
        if out.snapshot is not None:
            with self._snap_lock:
                self._snapshot = out.snapshot
        self.state_pub.put(out.state.message(self.state_pub.header(out.state.origin)))
        if out.imu is not None and self.imu_pub is not None:
            self.imu_pub.put(out.imu.message(self.imu_pub.header(out.state.origin)))
        if out.contacts is not None:
            self.contacts_pub.put(out.contacts.message(self.contacts_pub.header()))
        self.node.state, self.node.message = out.status.state, out.status.message

    def counters(self) -> dict[str, int]:
        return {**self.core.counters(), "camera_frames": self.camera_frames}


def setup(node: Node, cfg: SimConfig) -> SimService:
    service = SimService(node, cfg)
    node.log.info(favour_process())  # the 200 Hz loop first on a busy machine, where permitted
    return service


def main(argv: list[str] | None = None) -> int:
    return run_service("sim", SimConfig, setup, argv, description=__doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
