"""Stepping the simulated robot: position control units driven by the command targets, external
pushes, and the measured joint state (q, qd, actuator torque).

:class:`Simulator` owns one ``MjData``. Each :meth:`Simulator.advance` call holds the unit targets
constant (they are set from :class:`kagami.sim.command.CommandState` before the call) and steps
MuJoCo in C (``mj_step`` with ``nstep``), splitting the steps where a push starts or ends.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .actuator import mujoco_ctrl
from .model import SimModel
from .wrench import Push, WrenchSchedule


class Simulator:
    """One simulated robot (single-threaded; the service's loop owns it)."""

    def __init__(self, sim: SimModel, data: mujoco.MjData | None = None) -> None:
        self.sim = sim
        self.model = sim.model
        self.data = data if data is not None else sim.initial_data()
        self.dt = float(self.model.opt.timestep)
        self.wrenches = WrenchSchedule(self.model.nbody)
        self.steps = 0
        self.instabilities = 0
        self._imu_sum = np.zeros(6)
        self._imu_count = 0

    @property
    def time(self) -> float:
        return float(self.data.time)

    def set_targets(self, position: np.ndarray, velocity: np.ndarray) -> None:
        """Command every position control unit (arrays over ``SimModel.joints``)."""
        self.data.ctrl[self.sim.actuator_ids] = mujoco_ctrl(self.sim.unit, position, velocity)

    def push(self, body: str, force: np.ndarray, torque: np.ndarray, duration: float) -> Push:
        """Push robot ``body`` from now for ``duration`` s (KeyError for an unknown body)."""
        return self.wrenches.add(body, self.sim.body_id(body), force, torque, self.time, duration)

    def advance(self, nstep: int) -> None:
        """Step the physics ``nstep`` times (pushes switched on and off at their step)."""
        left = int(nstep)
        while left > 0:
            t = self.time
            self.data.xfrc_applied[:] = self.wrenches.xfrc(t)
            change = self.wrenches.next_change(t)
            k = left if math.isinf(change) else max(1, min(left, math.ceil((change - t) / self.dt - 1e-9)))
            if self.sim.imu is None:
                mujoco.mj_step(self.model, self.data, nstep=k)
            else:
                self._step_with_imu(k)
            left -= k
            self.steps += k
        self.data.xfrc_applied[:] = self.wrenches.xfrc(self.time)
        if not np.all(np.isfinite(self.data.qpos)):
            self._recover()

    def _recover(self) -> None:
        """Numerical blow-up (should not happen): reset to the reference posture, count it."""
        self.instabilities += 1
        t = self.time
        mujoco.mj_resetData(self.model, self.data)  # the floating base back at its start pose (qpos0)
        self.data.qpos[self.sim.qpos_adr] = self.sim.reference
        self.data.time = t
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Measured (q, qd, tau) of ``SimModel.joints``; tau is the units' output torque."""
        d = self.data
        return (d.qpos[self.sim.qpos_adr].copy(), d.qvel[self.sim.dof_adr].copy(),
                d.actuator_force[self.sim.actuator_ids].copy())

    def _step_with_imu(self, nstep: int) -> None:
        """Step one at a time, summing MuJoCo's gyro and accelerometer readings of every step."""
        imu = self.sim.imu
        assert imu is not None
        d = self.data.sensordata
        for _ in range(nstep):
            mujoco.mj_step(self.model, self.data)
            self._imu_sum[:3] += d[imu.gyro_adr:imu.gyro_adr + 3]
            self._imu_sum[3:] += d[imu.accel_adr:imu.accel_adr + 3]
            self._imu_count += 1

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """The IMU's noiseless (gyro rad/s, specific force m/s^2), IMU frame, averaged over the physics
        steps since the previous call (a MEMS IMU's decimation filter: the sample is the mean over its
        interval, so integrating the gyro sample by sample loses nothing between samples); the current
        reading when no step ran. ValueError without an IMU."""
        imu = self.sim.imu
        if imu is None:
            raise ValueError("this model has no IMU (floating base only)")
        if self._imu_count == 0:
            d = self.data.sensordata
            return d[imu.gyro_adr:imu.gyro_adr + 3].copy(), d[imu.accel_adr:imu.accel_adr + 3].copy()
        mean = self._imu_sum / self._imu_count
        self._imu_sum[:] = 0.0
        self._imu_count = 0
        return mean[:3], mean[3:]

    def applied(self) -> list[str]:
        """Names of the bodies pushed right now."""
        return sorted({p.body for p in self.wrenches.active(self.time)})
