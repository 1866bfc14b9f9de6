"""A stand-in retarget process for servo tests: publishes JointReference at 200 Hz (the profile's
reference posture plus a slow sine on one elbow) until killed. Run: python ref_source.py <bus flags>."""

from __future__ import annotations

import sys
import time

import numpy as np

from kagami.protocol import JointReference
from kagami.robot import load_profile
from kagami.runtime.node import Node
from kagami.runtime.service import run_service


def setup(node: Node, _cfg: None) -> None:
    profile = load_profile("talos")  # names and reference posture only (no model build: fast start)
    names = list(profile.reference_joints)
    q0 = np.array([profile.reference_posture.get(n, 0.0) for n in names])
    i = names.index("arm_left_4_joint")
    pub = node.publisher("retarget/reference", JointReference)
    t0 = time.monotonic()

    def tick(now_ns: int) -> None:
        t = now_ns / 1e9 - t0
        q, qd = q0.copy(), np.zeros(len(names))
        q[i] += 0.1 * np.sin(t)
        qd[i] = 0.1 * np.cos(t)
        pub.put(JointReference(header=pub.header(), names=names, q=q.tolist(), qd=qd.tolist(),
                               qdd=np.zeros(len(names)).tolist()))
    node.rate_loop(200.0, tick, name="refs")


if __name__ == "__main__":
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class NoConfig:
        pass
    sys.exit(run_service("refsource", NoConfig, setup, sys.argv[1:]))
