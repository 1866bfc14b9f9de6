"""The sim's functional core: one loop tick from the decoded inputs and the clock to what to publish.

Per tick (:meth:`SimCore.tick`, at ``state_hz`` on the monotonic clock): the hold-on-timeout
watchdog (``command``), the units' targets, the physics steps due (``pacing``: paced to ``speed``
x wall time, at most ``catch_up`` ticks' worth per tick, or free-running for a fixed share of the
tick), then the outputs — the joint state
(stamped with the time its simulated time was due on the wall clock), every
``state_hz / contacts_hz``-th tick the ground-truth contacts (``contacts``), the service status
and, when a renderer wants it, a copy of the physics state. Between ticks :meth:`SimCore.handle`
applies joint commands (newest stamp per source only, validated and clamped), hand commands and
pushes (``physics``), counting what it applied, dropped and rejected.

No Zenoh, no runtime, no threads: the service (``service.py``) queues the bus's messages and calls
:meth:`SimCore.handle` and :meth:`SimCore.tick` from its one loop thread; tests call them directly.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from kagami.protocol import (Contact, ContactReport, ExternalWrench, HandCommand, Header, Imu, JointCommand,
                             JointState, ObjectPose, Trace)

from .command import CommandError, CommandState, closure_of, hand_targets, validate_command
from .contacts import BodyContact, BodyPose, object_poses, robot_contacts
from .imu import ImuNoise, ImuSensor
from .model import SimModel
from .pacing import Pacer, RealTimeFactor
from .physics import Simulator

FREE_RUN_BUDGET = 0.8
"""Free-running: fraction of each tick spent stepping (the rest publishes and sleeps)."""
FREE_RUN_CHUNK = 10
"""Free-running: physics steps between two looks at the clock."""
CATCH_UP = 4
"""Paced: a tick steps at most this many ticks' worth of physics at ``speed`` (behind, the sim
catches up at 4x its speed and still publishes every tick; see pacing)."""

Input = JointCommand | HandCommand | ExternalWrench
"""The messages :meth:`SimCore.handle` takes (``robot/command``, ``robot/hands``, ``sim/wrench``)."""


@dataclass(frozen=True)
class SimSettings:
    """The core's settings (rates in Hz, times in seconds). The first four are also options of the
    sim service, same names and help (``--state-hz``, ``KAGAMI_SIM_STATE_HZ``): the service config
    nests this one; the ``internal`` ones are not options."""

    speed: float = field(default=1.0, metadata={
        "help": "simulated seconds per wall second; 0 = free-running (as fast as possible)"})
    state_hz: float = field(default=200.0, metadata={
        "help": "JointState publication rate (wall clock), Hz; also the command/step tick"})
    contacts_hz: float = field(default=20.0, metadata={
        "help": "ContactReport publication rate, Hz"})
    command_timeout_s: float = field(default=0.2, metadata={
        "help": "a joint command older than this (wall clock) makes the robot hold"})
    snapshots: bool = field(default=False, metadata={"internal": True})
    """Copy the physics state every tick (for an offscreen renderer on another thread)."""
    free_run_budget: float = field(default=FREE_RUN_BUDGET, metadata={"internal": True})
    free_run_chunk: int = field(default=FREE_RUN_CHUNK, metadata={"internal": True})
    catch_up: int = field(default=CATCH_UP, metadata={"internal": True})
    imu: ImuNoise = field(default_factory=ImuNoise, metadata={"internal": True})
    """The IMU's error model (floating base); the service sets it from its ``--imu-*`` options."""

    def __post_init__(self) -> None:
        if not (self.state_hz > 0 and self.contacts_hz > 0):
            raise ValueError("rates must be positive")
        if not (0 < self.free_run_budget <= 1 and self.free_run_chunk >= 1 and self.catch_up >= 1):
            raise ValueError("the free-running budget must be in (0, 1], the chunk and the catch-up at least one")

    @property
    def contact_every(self) -> int:
        """Ticks between two contact reports."""
        return max(1, round(self.state_hz / self.contacts_hz))


@dataclass(frozen=True)
class Rejection:
    """An input that was refused whole: counted as ``counter``; the service logs it with ``topic``."""

    counter: str
    topic: str
    error: Exception


@dataclass(frozen=True, eq=False)
class StateOut:
    """The joint state after a tick (over ``SimModel.joints``), without its header."""

    names: list[str]
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    sample_ns: int | None
    """When the state's simulated time was due on the monotonic clock (None: free-running or no schedule yet)."""
    origin: Trace | None
    """Trace of the newest joint command applied (the state's cause)."""

    def message(self, header: Header) -> JointState:
        return JointState(header=header, names=self.names, q=self.q.tolist(), qd=self.qd.tolist(),
                          tau=self.tau.tolist(), sample_ns=self.sample_ns)


@dataclass(frozen=True, eq=False)
class ImuOut:
    """The torso IMU's measured sample after a tick (noise and bias added), without its header."""

    frame: str
    gyro: np.ndarray
    """rad/s, IMU frame."""
    accel: np.ndarray
    """Specific force, m/s^2, IMU frame."""
    sample_ns: int | None
    """As :attr:`StateOut.sample_ns` (the same instant)."""

    def message(self, header: Header) -> Imu:
        return Imu(header=header, frame=self.frame, angular_velocity=self.gyro.tolist(),
                   linear_acceleration=self.accel.tolist(), sample_ns=self.sample_ns)


@dataclass(frozen=True)
class ContactsOut:
    """Ground truth after a tick: contacts on the robot, bodies pushed now, scene object poses."""

    contacts: list[BodyContact]
    applied: list[str]
    objects: list[BodyPose]

    def message(self, header: Header) -> ContactReport:
        return ContactReport(
            header=header, applied=self.applied,
            contacts=[Contact(body=c.body, other=c.other, force=list(c.force), position=list(c.position))
                      for c in self.contacts],
            objects=[ObjectPose(name=o.name, position=list(o.position), quaternion=list(o.quaternion))
                     for o in self.objects])


@dataclass(frozen=True)
class Status:
    """The service's health state and message after a tick."""

    state: Literal["ok", "degraded"]
    message: str


@dataclass(frozen=True, eq=False)
class Snapshot:
    """A copy of the physics state (MuJoCo ``qpos``, ``qvel``, ``time``) for rendering it elsewhere."""

    qpos: np.ndarray
    qvel: np.ndarray
    time: float


@dataclass(frozen=True, eq=False)
class TickOutput:
    """What one tick publishes: always the state and the status; contacts and a snapshot when due."""

    state: StateOut
    status: Status
    contacts: ContactsOut | None = None
    snapshot: Snapshot | None = None
    steps: int = 0
    """Physics steps this tick ran."""
    imu: ImuOut | None = None
    """The torso IMU's sample (floating base), every tick."""


class SimCore:
    """The simulated robot with its command watchdog and pacing (single-threaded: one loop owns it).

    ``clock`` (monotonic seconds) times the free-running budget and the real-time factor; the ticks'
    own times come with each call (``now_ns``, the loop's monotonic deadline).
    """

    def __init__(self, sim: SimModel, settings: SimSettings | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.settings = s = settings or SimSettings()
        self.model = sim
        self.sim = Simulator(sim)
        self.commands = CommandState(sim, s.command_timeout_s)
        self.imu_sensor = ImuSensor(s.imu) if sim.imu is not None else None
        self._imu_time = 0.0
        # steps of one tick at ``speed`` (speed x physics rate / tick rate; rounding of 1 / dt ignored)
        per_tick = max(1, math.ceil(s.speed / (s.state_hz * self.sim.dt) - 1e-9))
        self.pacer = Pacer(self.sim.dt, s.speed, max_steps=s.catch_up * per_tick)
        self.rtf = RealTimeFactor()
        self.clock = clock
        self.names = list(sim.joints)
        self.origin: Trace | None = None
        self.last_stamp: dict[str, int] = {}
        """Newest applied joint command stamp per source (older ones are out of order)."""
        self.ticks = 0
        self.events: dict[str, int] = {}
        """Inputs applied, dropped and rejected, by counter name (a name appears once counted)."""

    # -------------------------------------------------------------- inputs
    def handle(self, msg: Input, now_ns: int) -> Rejection | None:
        """Apply one input received before the tick at ``now_ns``; the rejection, if refused."""
        if isinstance(msg, JointCommand):
            return self._joint_command(msg, now_ns / 1e9)
        if isinstance(msg, HandCommand):
            return self._hand_command(msg)
        if isinstance(msg, ExternalWrench):
            return self._push(msg)
        raise TypeError(f"not a sim input: {type(msg).__name__}")

    def _joint_command(self, msg: JointCommand, wall: float) -> Rejection | None:
        """Newest per source, validated and clamped (``command``); the state's origin from then on."""
        src, stamp = msg.header.source, msg.header.stamp_ns
        if stamp <= self.last_stamp.get(src, -1):
            self._count("commands_out_of_order")
            return None
        try:
            targets = validate_command(self.model, msg.names, msg.position, msg.velocity)
        except CommandError as exc:
            return self._reject("commands_rejected", "robot/command", exc)
        self.last_stamp[src] = stamp
        if targets.clamped:
            self._count("commands_clamped_values", targets.clamped)
        self.commands.apply(targets, wall)
        self.origin = msg.header.trace()
        self._count("commands_applied")
        return None

    def _hand_command(self, msg: HandCommand) -> Rejection | None:
        """The hand's joints to the commanded closure (not watched by the watchdog)."""
        try:
            targets = hand_targets(self.model, msg.side, closure_of(msg.action, msg.closure))
        except CommandError as exc:
            return self._reject("hand_commands_rejected", "robot/hands", exc)
        self.commands.apply(targets, joint_command=False)
        self._count("hand_commands_applied")
        return None

    def _push(self, msg: ExternalWrench) -> Rejection | None:
        """An external push on a robot body from now on, for its duration in simulated time."""
        try:
            self.sim.push(msg.body, np.array(msg.force), np.array(msg.torque), msg.duration_s)
        except (KeyError, ValueError) as exc:
            return self._reject("wrenches_rejected", "sim/wrench", exc)
        self._count("wrenches_applied")
        return None

    def _reject(self, counter: str, topic: str, exc: Exception) -> Rejection:
        self._count(counter)
        return Rejection(counter, topic, exc)

    def _count(self, name: str, n: int = 1) -> None:
        self.events[name] = self.events.get(name, 0) + n

    # -------------------------------------------------------------- the tick
    def tick(self, now_ns: int) -> TickOutput:
        """Watchdog, targets, the physics steps due at ``now_ns``, then the outputs (module doc)."""
        wall = now_ns / 1e9
        q, _, _ = self.sim.state()
        holding = self.commands.check(wall, q)
        self.sim.set_targets(self.commands.position, self.commands.velocity)
        steps = self._advance(wall)
        self.rtf.add(self.clock(), self.sim.time)
        data = self.sim.data
        snapshot = Snapshot(data.qpos.copy(), data.qvel.copy(), self.sim.time) if self.settings.snapshots else None
        state = self._state()
        contacts = self._contacts() if self.ticks % self.settings.contact_every == 0 else None
        self.ticks += 1
        return TickOutput(state, self._status(wall, holding), contacts, snapshot, steps, self._imu(state.sample_ns))

    def _imu(self, sample_ns: int | None) -> ImuOut | None:
        """The IMU sampled at the tick's simulated time (noise over the interval since the last sample)."""
        if self.imu_sensor is None or self.model.imu is None:
            return None
        dt = self.sim.time - self._imu_time
        if not dt > 0:
            dt = self.sim.dt
        self._imu_time = self.sim.time
        gyro, accel = self.imu_sensor.sample(*self.sim.imu(), dt)
        return ImuOut(self.model.imu.link, gyro, accel, sample_ns)

    def _advance(self, wall: float) -> int:
        """Paced: the steps that bring simulated time level with the schedule; free-running: chunks
        of steps for ``free_run_budget`` of the tick. Returns the number of steps."""
        before = self.sim.steps
        s = self.settings
        if self.pacer.free:
            deadline = self.clock() + s.free_run_budget / s.state_hz
            while self.clock() < deadline:
                self.sim.advance(s.free_run_chunk)
        else:
            self.sim.advance(self.pacer.steps_due(wall, self.sim.time))
        return self.sim.steps - before

    def _state(self) -> StateOut:
        q, qd, tau = self.sim.state()
        wall = self.pacer.wall_at(self.sim.time)  # the state's simulated time on the monotonic clock
        return StateOut(self.names, q, qd, tau, None if wall is None else max(0, int(wall * 1e9)), self.origin)

    def _contacts(self) -> ContactsOut:
        data = self.sim.data
        return ContactsOut(robot_contacts(self.model, data), self.sim.applied(), object_poses(self.model, data))

    def _status(self, wall: float, holding: bool) -> Status:
        rtf = self.rtf.value()
        if holding:
            age = self.commands.age(wall) or 0.0
            return Status("degraded", f"holding: last joint command {age:.2f} s ago; rtf={rtf:.2f}")
        return Status("ok", f"rtf={rtf:.2f} sim_time={self.sim.time:.1f}s")

    # -------------------------------------------------------------- health
    def counters(self) -> dict[str, int]:
        """The simulation's counters and the input events (for ServiceHealth)."""
        return {**self.events, "rtf_percent": int(round(100 * self.rtf.value())),
                "sim_time_ms": int(1000 * self.sim.time), "physics_steps": self.sim.steps,
                "holding": int(self.commands.holding), "command_timeouts": self.commands.timeouts,
                "lag_drops": self.pacer.lag_drops, "instabilities": self.sim.instabilities,
                "wrenches_capped": self.sim.wrenches.capped}
