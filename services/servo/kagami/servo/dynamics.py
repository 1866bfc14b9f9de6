"""Rigid-body dynamics terms of Eqs. 19-20 from Pinocchio, in the servo's joint order.

Ĥ(q) by the composite rigid body algorithm (CRBA, upper triangle mirrored), Ĉ(q, q̇) q̇ as the
nonlinear effects minus gravity (RNEA with zero acceleration), τ̂_g(q) as the generalized
gravity, and the Coriolis matrix Ĉ (Pinocchio's, which satisfies Ḣ = Ĉ + Ĉᵀ) for the momentum
observer. Model joints that the servo does not control (e.g. grippers) stay at ``q_rest`` with
zero velocity; their rows and columns are dropped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class Terms:
    H: np.ndarray
    c: np.ndarray
    g: np.ndarray
    C: np.ndarray | None = None


class Dynamics:
    """Dynamics of the joints ``names`` of a Pinocchio model (single-DoF joints)."""

    def __init__(self, model: pin.Model, names: Sequence[str], q_rest: np.ndarray | None = None) -> None:
        self.model = model
        self.data = model.createData()
        self.names = tuple(names)
        q_idx, v_idx = [], []
        for name in self.names:
            if not model.existJointName(name):
                raise KeyError(f"joint {name!r} not in the dynamics model")
            j = model.joints[model.getJointId(name)]
            if j.nq != 1 or j.nv != 1:
                raise ValueError(f"joint {name!r} has nq={j.nq}, nv={j.nv}: only 1-DoF joints are supported")
            q_idx.append(j.idx_q)
            v_idx.append(j.idx_v)
        self.q_idx = np.array(q_idx, dtype=int)
        self.v_idx = np.array(v_idx, dtype=int)
        self.q_rest = pin.neutral(model) if q_rest is None else np.asarray(q_rest, float).copy()
        self._v = np.zeros(model.nv)
        self.q_min = model.lowerPositionLimit[self.q_idx].copy()
        self.q_max = model.upperPositionLimit[self.q_idx].copy()
        self.qd_max = model.velocityLimit[self.v_idx].copy()
        self.tau_max = model.effortLimit[self.v_idx].copy()

    def full(self, q: np.ndarray, qd: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        qf = self.q_rest.copy()
        qf[self.q_idx] = q
        vf = self._v.copy()
        if qd is not None:
            vf[self.v_idx] = qd
        return qf, vf

    def _sub(self, M: np.ndarray) -> np.ndarray:
        return M[np.ix_(self.v_idx, self.v_idx)]

    def mass(self, q: np.ndarray) -> np.ndarray:
        qf, _ = self.full(q)
        M = pin.crba(self.model, self.data, qf)
        M = np.triu(M) + np.triu(M, 1).T
        return self._sub(M)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        qf, _ = self.full(q)
        return pin.computeGeneralizedGravity(self.model, self.data, qf)[self.v_idx].copy()

    def terms(self, q: np.ndarray, qd: np.ndarray, coriolis_matrix: bool = False) -> Terms:
        """Ĥ, Ĉq̇, τ̂_g (and optionally the Coriolis matrix) at (q, q̇)."""
        qf, vf = self.full(q, qd)
        H = pin.crba(self.model, self.data, qf)
        H = self._sub(np.triu(H) + np.triu(H, 1).T)
        nle = pin.nonLinearEffects(self.model, self.data, qf, vf)[self.v_idx]
        g = pin.computeGeneralizedGravity(self.model, self.data, qf)[self.v_idx].copy()
        C = self._sub(pin.computeCoriolisMatrix(self.model, self.data, qf, vf)) if coriolis_matrix else None
        return Terms(H=H, c=nle - g, g=g, C=C)

    def forward(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = Ĥ⁻¹(τ − Ĉq̇ − τ̂_g) for the controlled joints (uncontrolled ones held)."""
        t = self.terms(q, qd)
        return np.linalg.solve(t.H, tau - t.c - t.g)
