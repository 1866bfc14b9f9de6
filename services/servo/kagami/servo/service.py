"""Kagami servo service: 200 Hz computed torque, floating mode and torque-to-position transformer
(paper Sections VII-VIII).

Subscribes to joint references (retarget), the robot state, hand commands (passed straight to the
robot) and servo commands (stop / resume / estop / reset); publishes joint commands to the
position-controlled robot at exactly the loop rate and ServoStatus at 10 Hz and on every mode
change. The control logic is :mod:`kagami.servo.core`; see services/servo/README.md.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from kagami.protocol import HandCommand, JointCommand, JointReference, JointState, ServoCommand, ServoStatus
from kagami.robot import default_params_path
from kagami.runtime import Node, nest, opt, profile_opt, run_service
from kagami.runtime.priority import favour_process, realtime_process

from . import latch as latchmod
from .modes import STARTUP_REASON
from .core import CoreConfig, ServoCore, TickResult
from .robot import ServoRobot
from .transformer import UnitParams


@dataclass(frozen=True)
class ServoConfig:
    profile: str = profile_opt("robot profile: a name (talos) or a path to a profile .toml")
    unit_params: str = opt("", "identified position-control-unit parameters (JSON from `kagami servo identify`); "
                               "default: robot/kagami/robot/params/<profile>.json")
    core: CoreConfig = nest(CoreConfig)
    """The core's settings, options of the same names (``--rate-hz``, ``--kp``, ...)."""
    torque_scale: float = opt(1.0, "scale of the URDF effort limits used for torque saturation")
    phase_lock_s: float = opt(3.0, "at start, wait up to this long for the robot state and start the loop just "
                                   "after it (same-host robot or sim); 0 = start at once")
    status_hz: float = opt(10.0, "ServoStatus rate, Hz (also sent on every mode change)")
    state_dir: str = opt("", "directory of the servo's state file (the operator's e-stop/stop latch, kept "
                             "across a crash and restart); default $XDG_STATE_HOME/kagami or "
                             "~/.local/state/kagami")
    realtime_priority: int = opt(20, "SCHED_FIFO priority of the servo's threads where permitted (root, "
                                     "CAP_SYS_NICE or RLIMIT_RTPRIO), so an e-stop is not queued behind "
                                     "busy processes; 0 = off (niceness only, as where not permitted)")


def default_state_dir() -> Path:
    """``$XDG_STATE_HOME/kagami``, else ``~/.local/state/kagami``."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "kagami"


PHASE_MARGIN_NS = 800_000
"""Servo tick this long after the robot's typical state publication (transport and scheduling)."""


class ServoService:
    """Wiring of :class:`ServoCore` to the bus: handlers store inputs, the rate loop runs the tick."""

    def __init__(self, node: Node, cfg: ServoConfig) -> None:
        if not (cfg.core.rate_hz > 0 and cfg.status_hz > 0):
            raise ValueError("rates must be positive")
        self.node = node
        self.cfg = cfg
        self.robot = ServoRobot.load(cfg.profile)
        path = Path(cfg.unit_params) if cfg.unit_params else default_params_path(self.robot.profile.name)
        if not path.is_file():
            raise ValueError(f"no unit parameter file {path}: run `kagami servo identify` with the robot (or sim) up")
        unit = UnitParams.load(path)
        self.state_path = latchmod.state_file(Path(cfg.state_dir) if cfg.state_dir else default_state_dir(),
                                              node.robot, node.service_id)
        record, unreadable = self._load_latch()
        self.core = ServoCore(self.robot.dynamics, unit, self.robot.limits(unit, torque_scale=cfg.torque_scale),
                              cfg.core, start=latchmod.start_mode(record, auto_start=cfg.core.auto_start,
                                                                  unreadable=unreadable),
                              latch=latchmod.start_latch(record, unreadable=unreadable))
        self.saved_latch = self.core.latch
        self._save_latch(running=True)  # before any command: a crash from now on restarts halted
        self._pub_lock = threading.Lock()
        """Orders robot/command between the loop and the e-stop path (no tick overtakes an e-stop)."""
        self.names = list(self.robot.names)
        self.status_period_ns = int(1e9 / cfg.status_hz)
        self.next_status_ns = 0
        self.command_pub = node.publisher("robot/command", JointCommand)
        self.status_pub = node.publisher("servo/status", ServoStatus)
        self.hands_pub = node.publisher("robot/hands", HandCommand)
        node.subscribe("retarget/reference", JointReference, self._on_reference)
        node.subscribe("robot/state", JointState, self._on_state)
        node.subscribe("hands/command", HandCommand, self._on_hands)
        node.subscribe("servo/command", ServoCommand, self._on_command)
        node.watch_alive(self._on_alive)
        node.add_counters(self.core.counters)
        if self.core.mode.mode != "halted" or not self.core.mode.auto_start:
            node.log.warning(f"servo starts {self.core.mode.mode}: {self.core.mode.reason}",
                             extra={"state_file": str(self.state_path)})
        self._phase_lock(cfg.phase_lock_s)
        node.rate_loop(cfg.core.rate_hz, self.tick, name="servo")
        node.log.info("servo ready", extra={"profile": self.robot.profile.name, "joints": len(self.names),
                                            "params": path.name, "strategy": self.core.strategy})

    def _phase_lock(self, wait_s: float) -> None:
        """Start the loop just after the robot's state arrives (robot state on this host's clock).

        Both loops then run on absolute deadlines of the same clock and stay in phase: each command
        reaches the robot before its next tick (n = 1 in ``timing``), computed from a fresh state.
        Without a robot state within ``wait_s`` the loop starts unlocked (the horizon still adapts).
        """
        if wait_s <= 0:
            return
        grid = self.core.grid
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and not self.node.stop.is_set():
            if grid.phase_ns is not None and len(grid._offsets) >= 20 and grid.local_clock:  # noqa: SLF001
                break
            time.sleep(0.02)
        offset = grid.publish_offset_ns()
        if offset is None or not grid.local_clock:
            self.node.log.info("no robot state on this host's clock yet: servo loop not phase-locked")
            return
        target = grid.next_phase_time(time.monotonic_ns(), offset + PHASE_MARGIN_NS)
        assert target is not None
        while time.monotonic_ns() < target:
            time.sleep(max(0.0, (target - time.monotonic_ns()) / 1e9 - 0.0002))
        self.node.log.info("servo loop phase-locked to the robot state", extra={"offset_ms": round(offset / 1e6, 2)})

    # -------------------------------------------------------------- the latch on disk
    def _load_latch(self) -> tuple[latchmod.LatchRecord | None, bool]:
        try:
            return latchmod.load(self.state_path), False
        except latchmod.LatchFileError as exc:
            self.node.count_error("state_file_errors", "state", exc)
            return None, True

    def _save_latch(self, *, running: bool) -> None:
        """Write the operator latch (atomic, fsync'd); a failure is counted and logged, the servo
        goes on (its latch in memory still holds)."""
        latch = self.core.latch
        try:
            latchmod.save(self.state_path, latchmod.LatchRecord(latch, running, self.core.mode.reason,
                                                                time.time_ns()))
            self.saved_latch = latch
        except OSError as exc:
            self.node.count_error("state_file_errors", "state", exc)

    def close(self) -> None:
        """A clean exit: the latch stays, ``running`` is cleared (the next start is not a crash restart)."""
        self.node.stop.set()
        for loop in self.node.loops:
            loop.join(timeout=2.0)
        self._save_latch(running=False)

    # -------------------------------------------------------------- inputs (Zenoh threads)
    def _on_reference(self, msg: JointReference) -> None:
        try:
            self.core.on_reference(msg.names, msg.q, msg.qd, msg.qdd, source=msg.header.source, seq=msg.header.seq,
                                   stamp_ns=msg.header.stamp_ns, recv_ns=time.monotonic_ns(),
                                   trace=msg.header.trace())
        except ValueError as exc:
            self.node.count_error("references_rejected", "retarget/reference", exc)

    def _on_state(self, msg: JointState) -> None:
        try:
            self.core.on_state(msg.names, msg.q, msg.qd, msg.tau, msg.header.stamp_ns, time.monotonic_ns(),
                               msg.header.trace(), msg.sample_ns)
        except ValueError as exc:
            self.node.count_error("states_rejected", "robot/state", exc)

    def _on_hands(self, msg: HandCommand) -> None:
        """Hand commands bypass tracking (paper Section V): passed straight to the robot."""
        self.hands_pub.put(HandCommand(header=self.hands_pub.header(msg.header.trace()), side=msg.side,
                                       action=msg.action, closure=msg.closure))
        self.node.metrics.count("hand_commands_passed")

    def _on_alive(self, service: str, alive: bool) -> None:
        if not alive and self.core.on_source_gone(service):
            self.node.metrics.count("reference_source_lost")
            self.node.log.warning(f"reference source {service} left the bus: references stale")

    def _on_command(self, msg: ServoCommand) -> None:
        if msg.action == "estop":
            self._estop()
        else:
            self.core.on_command(msg.action)
        self.node.log.info(f"servo command: {msg.action}", extra={"from": msg.header.source, "reason": msg.reason})

    def _estop(self) -> None:
        """The safety path, on the Zenoh thread that delivered the e-stop (not at the next tick):
        latch it, command the position hold at once, make it durable, then confirm it."""
        with self._pub_lock:
            hold = self.core.latch_estop()
            if hold is not None:
                self.command_pub.put(JointCommand(header=self.command_pub.header(), names=self.names,
                                                  position=hold.tolist(), velocity=[0.0] * len(self.names)))
        self.core.latch = "estop"
        self._save_latch(running=True)
        self.status_pub.put(self.status(estop=True))
        self.node.metrics.count("estops")

    # -------------------------------------------------------------- the loop
    def tick(self, now_ns: int) -> None:
        res = self.core.tick(now_ns)
        changed = False
        if res is not None:
            self._publish_command(res)
            changed = res.mode_changed
            if changed:
                self.node.log.info(f"mode {self.core.mode.mode}: {self.core.mode.reason}")
        if self.core.latch != self.saved_latch:
            self._save_latch(running=True)
        if changed or now_ns >= self.next_status_ns:  # by time: skipped ticks do not slow the status
            self.status_pub.put(self.status())
            if now_ns >= self.next_status_ns:
                self.next_status_ns += self.status_period_ns
                if self.next_status_ns <= now_ns:  # fell behind (stall): re-align, no burst
                    self.next_status_ns = now_ns + self.status_period_ns

    def _publish_command(self, res: TickResult) -> None:
        if res.position is None:  # a stale robot state: no command (the robot's watchdog holds)
            return
        with self._pub_lock:
            if self.core.estop_pending():  # an e-stop arrived during this tick: its hold, not this command
                res = self.core.estop_hold(res)
            self.command_pub.put(JointCommand(
                header=self.command_pub.header(res.trace), names=self.names, position=res.position.tolist(),
                velocity=None if res.velocity is None else res.velocity.tolist()))

    def status(self, *, estop: bool = False) -> ServoStatus:
        """The current ServoStatus (``estop``: the e-stop just latched, before the tick applies it)."""
        core = self.core
        waiting = not core.tick_count() and core.mode.reason == STARTUP_REASON
        reason = "waiting for robot state" if waiting else core.mode.reason
        if estop:
            return ServoStatus(header=self.status_pub.header(), mode="estop", contact=core.detector.contact,
                               residual=core.residual, threshold=core.detector.on, reason="e-stop",
                               tracking_error_max=0.0)
        loop = self.node.loops[0].timer.stats() if self.node.loops else None
        return ServoStatus(header=self.status_pub.header(), mode=core.mode.mode, contact=core.detector.contact,
                           residual=core.residual, threshold=core.detector.on, reason=reason[:200], loop=loop,
                           tracking_error_max=core.tracking_error_max)


def setup(node: Node, cfg: ServoConfig) -> ServoService:
    service = ServoService(node, cfg)
    # the e-stop path and the 200 Hz loop first on a busy machine, where permitted
    node.log.info(realtime_process(cfg.realtime_priority) or favour_process())
    return service


def main(argv: list[str] | None = None) -> int:
    return run_service("servo", ServoConfig, setup, argv, description=__doc__ or "")


if __name__ == "__main__":
    sys.exit(main())
