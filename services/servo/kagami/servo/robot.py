"""The servo's view of a robot profile: joints, Pinocchio dynamics and limits.

The servo controls the profile's reference joints (active joints minus the hands, which are
passed through). Dynamics come from the same reduced Pinocchio model retargeting uses
(``kagami.robot.model.build_model``); position limits from the URDF, velocity limits from the
profile, torque limits the smaller of the URDF effort limit and the identified unit saturation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kagami.robot import RobotProfile, load_profile
from kagami.robot.model import RobotModel, build_model

from .dynamics import Dynamics
from .safety import Limits
from .transformer import UnitParams


@dataclass(frozen=True, eq=False)
class ServoRobot:
    profile: RobotProfile
    model: RobotModel
    dynamics: Dynamics
    names: tuple[str, ...]

    @staticmethod
    def load(profile: str) -> ServoRobot:
        prof = load_profile(profile)
        rm = build_model(prof)
        names = prof.reference_joints
        return ServoRobot(prof, rm, Dynamics(rm.model, names, q_rest=rm.q_reference), names)

    def limits(self, unit: UnitParams | None = None, margin: float | None = None,
               torque_scale: float = 1.0) -> Limits:
        d = self.dynamics
        m = self.profile.position_margin if margin is None else margin
        tau = d.tau_max * torque_scale
        if unit is not None:
            tau = np.minimum(tau, unit.select(self.names).tau_max)
        qd = np.array([self.profile.velocity_limits[n] for n in self.names])
        return Limits(q_min=d.q_min + m, q_max=d.q_max - m, qd_max=qd, tau_max=tau)

    @property
    def q_reference(self) -> np.ndarray:
        return self.model.q_reference[self.dynamics.q_idx].copy()
