"""Kagami sim service: MuJoCo plays the position-controlled humanoid (issue 4).

Subscribes to joint commands, hand commands and external pushes; steps the physics at 1 kHz with
one position control unit per joint, paced to real time (or ``--speed``); publishes the joint state
at 200 Hz and ground-truth contacts at 20 Hz. See services/sim/README.md.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from .camera import VIEWS, Camera, write_png  # first: sets MUJOCO_GL=egl (if unset) before MuJoCo loads

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from kagami.protocol import (Contact, ContactReport, ExternalWrench, HandCommand, JointCommand, JointState,
                             ObjectPose, Trace)
from kagami.runtime import Node, opt, profile_opt, run_service
from kagami.runtime.priority import favour_process

from .command import CommandError, CommandState, closure_of, hand_targets, validate_command
from .contacts import object_poses, robot_contacts
from .model import build_model
from .pacing import Pacer, RealTimeFactor
from .physics import Simulator

FREE_RUN_BUDGET = 0.8
"""Free-running: fraction of each tick spent stepping (the rest publishes and sleeps)."""
FREE_RUN_CHUNK = 10
CATCH_UP = 4
"""Paced: a tick steps at most this many ticks' worth of physics at ``--speed`` (behind, the sim
catches up at 4x its speed and still publishes every tick; see pacing)."""
INBOX = 1000


@dataclass(frozen=True)
class SimConfig:
    profile: str = profile_opt("robot profile: a name (talos, g1) or a path to a profile .toml")
    physics_hz: float = opt(1000.0, "physics rate (1 / MuJoCo timestep), Hz")
    speed: float = opt(1.0, "simulated seconds per wall second; 0 = free-running (as fast as possible)")
    state_hz: float = opt(200.0, "JointState publication rate (wall clock), Hz; also the command/step tick")
    contacts_hz: float = opt(20.0, "ContactReport publication rate, Hz")
    command_timeout_s: float = opt(0.2, "a joint command older than this (wall clock) makes the robot hold")
    scene: bool = opt(False, "add the table, graspable objects and bin of the paper's first experiment")
    self_collision: bool = opt(True, "simulate the profile's self-collision pairs")
    passive: bool = opt(True, "keep the URDF's joint damping and friction (the physical joint)")
    camera_hz: float = opt(0.0, "render RGB + depth images at this rate into --camera-dir (0 = off)")
    camera_dir: str = opt("", "folder for rendered images: <view>_rgb.png, <view>_depth.npy (metres), "
                              "replaced atomically")
    camera_views: tuple[str, ...] = opt(("head",), "views to render: head, overview")
    camera_width: int = opt(320, "rendered image width, pixels")
    camera_height: int = opt(240, "rendered image height, pixels")


class SimService:
    """Wiring of the pure simulation core to the bus (one loop thread owns the simulator)."""

    def __init__(self, node: Node, cfg: SimConfig) -> None:
        if not (cfg.physics_hz > 0 and cfg.state_hz > 0 and cfg.contacts_hz > 0):
            raise ValueError("rates must be positive")
        if cfg.state_hz > cfg.physics_hz:
            raise ValueError("--state-hz cannot exceed --physics-hz")
        from kagami.robot import ProfileError, load_profile

        try:
            profile = load_profile(cfg.profile)
        except ProfileError as exc:
            raise ValueError(str(exc)) from None
        self.node = node
        self.cfg = cfg
        self.sim_model = build_model(profile, scene=cfg.scene, timestep=1.0 / cfg.physics_hz,
                                     passive=cfg.passive, self_collision=cfg.self_collision)
        self.sim = Simulator(self.sim_model)
        self.commands = CommandState(self.sim_model, cfg.command_timeout_s)
        per_tick = max(1, math.ceil(cfg.speed * cfg.physics_hz / cfg.state_hz))  # steps of one tick at --speed
        self.pacer = Pacer(self.sim.dt, cfg.speed, max_steps=CATCH_UP * per_tick)
        self.rtf = RealTimeFactor()
        self.contact_every = max(1, round(cfg.state_hz / cfg.contacts_hz))
        self.inbox: deque[object] = deque(maxlen=INBOX)
        self.origin: Trace | None = None
        self.last_stamp: dict[str, int] = {}
        self.ticks = 0
        self.names = list(self.sim_model.joints)
        self.state_pub = node.publisher("robot/state", JointState)
        self.contacts_pub = node.publisher("sim/contacts", ContactReport, express=False)
        node.subscribe("robot/command", JointCommand, self._enqueue)
        node.subscribe("robot/hands", HandCommand, self._enqueue)
        node.subscribe("sim/wrench", ExternalWrench, self._enqueue)
        node.add_counters(self.counters)
        node.rate_loop(cfg.state_hz, self.tick, name="sim")
        self.camera_frames = 0
        self._snapshot: tuple[np.ndarray, np.ndarray, float] | None = None
        self._snap_lock = threading.Lock()
        if cfg.camera_hz > 0:
            self._setup_camera(cfg)
        node.log.info("model ready", extra={"profile": profile.name, "joints": len(self.names),
                                            "self_pairs": len(self.sim_model.self_pairs),
                                            "scene": cfg.scene, "speed": cfg.speed})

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
        data.qpos[:], data.qvel[:], data.time = snap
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
    def _enqueue(self, msg: object) -> None:
        if len(self.inbox) == self.inbox.maxlen:
            self.node.metrics.count("inbox_overflow")
        self.inbox.append(msg)

    # -------------------------------------------------------------- the loop (one thread)
    def _handle(self, msg: object, wall: float) -> None:
        m = self.node.metrics
        if isinstance(msg, JointCommand):
            src, stamp = msg.header.source, msg.header.stamp_ns
            if stamp <= self.last_stamp.get(src, -1):
                m.count("commands_out_of_order")
                return
            try:
                targets = validate_command(self.sim_model, msg.names, msg.position, msg.velocity)
            except CommandError as exc:
                self.node.count_error("commands_rejected", "robot/command", exc)
                return
            self.last_stamp[src] = stamp
            if targets.clamped:
                m.count("commands_clamped_values", targets.clamped)
            self.commands.apply(targets, wall)
            self.origin = msg.header.trace()
            m.count("commands_applied")
        elif isinstance(msg, HandCommand):
            try:
                targets = hand_targets(self.sim_model, msg.side, closure_of(msg.action, msg.closure))
            except CommandError as exc:
                self.node.count_error("hand_commands_rejected", "robot/hands", exc)
                return
            self.commands.apply(targets, joint_command=False)
            m.count("hand_commands_applied")
        elif isinstance(msg, ExternalWrench):
            try:
                self.sim.push(msg.body, np.array(msg.force), np.array(msg.torque), msg.duration_s)
            except (KeyError, ValueError) as exc:
                self.node.count_error("wrenches_rejected", "sim/wrench", exc)
                return
            m.count("wrenches_applied")

    def tick(self, now_ns: int) -> None:
        wall = now_ns / 1e9
        while self.inbox:
            self._handle(self.inbox.popleft(), wall)
        q, _, _ = self.sim.state()
        holding = self.commands.check(wall, q)
        self.sim.set_targets(self.commands.position, self.commands.velocity)
        if self.pacer.free:
            deadline = time.monotonic() + FREE_RUN_BUDGET / self.cfg.state_hz
            while time.monotonic() < deadline:
                self.sim.advance(FREE_RUN_CHUNK)
        else:
            self.sim.advance(self.pacer.steps_due(wall, self.sim.time))
        self.rtf.add(time.monotonic(), self.sim.time)
        if self.cfg.camera_hz > 0:
            with self._snap_lock:
                self._snapshot = (self.sim.data.qpos.copy(), self.sim.data.qvel.copy(), self.sim.time)
        self._publish_state()
        if self.ticks % self.contact_every == 0:
            self._publish_contacts()
        self.ticks += 1
        self._report(wall, holding)

    def _publish_state(self) -> None:
        q, qd, tau = self.sim.state()
        wall = self.pacer.wall_at(self.sim.time)  # the state's simulated time on the monotonic clock
        self.state_pub.put(JointState(header=self.state_pub.header(self.origin), names=self.names,
                                      q=q.tolist(), qd=qd.tolist(), tau=tau.tolist(),
                                      sample_ns=None if wall is None else max(0, int(wall * 1e9))))

    def _publish_contacts(self) -> None:
        data = self.sim.data
        contacts = [Contact(body=c.body, other=c.other, force=list(c.force), position=list(c.position))
                    for c in robot_contacts(self.sim_model, data)]
        objects = [ObjectPose(name=o.name, position=list(o.position), quaternion=list(o.quaternion))
                   for o in object_poses(self.sim_model, data)]
        self.contacts_pub.put(ContactReport(header=self.contacts_pub.header(), contacts=contacts,
                                            applied=self.sim.applied(), objects=objects))

    def _report(self, wall: float, holding: bool) -> None:
        rtf = self.rtf.value()
        if holding:
            age = self.commands.age(wall) or 0.0
            self.node.state = "degraded"
            self.node.message = f"holding: last joint command {age:.2f} s ago; rtf={rtf:.2f}"
        else:
            self.node.state = "ok"
            self.node.message = f"rtf={rtf:.2f} sim_time={self.sim.time:.1f}s"

    def counters(self) -> dict[str, int]:
        return {"rtf_percent": int(round(100 * self.rtf.value())), "sim_time_ms": int(1000 * self.sim.time),
                "physics_steps": self.sim.steps, "holding": int(self.commands.holding),
                "command_timeouts": self.commands.timeouts, "lag_drops": self.pacer.lag_drops,
                "instabilities": self.sim.instabilities, "wrenches_capped": self.sim.wrenches.capped,
                "camera_frames": self.camera_frames}


def setup(node: Node, cfg: SimConfig) -> SimService:
    service = SimService(node, cfg)
    node.log.info(favour_process())  # the 200 Hz loop first on a busy machine, where permitted
    return service


def main(argv: list[str] | None = None) -> int:
    return run_service("sim", SimConfig, setup, argv, description=__doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
