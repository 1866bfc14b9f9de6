"""A joint reference stream the test plays at 200 Hz in place of retarget (servo and fault tests),
with its sine motion."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
import pytest

from kagami.protocol import JointReference

if TYPE_CHECKING:
    from kagami.servo.robot import ServoRobot


@dataclass
class Sine:
    """q_r = q0 + A sin(ω t) on some joints (with exact q̇_r, q̈_r)."""

    joints: dict[int, float]
    omega: float = np.pi

    def at(self, q0: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, qd, qdd = q0.copy(), np.zeros_like(q0), np.zeros_like(q0)
        for i, a in self.joints.items():
            q[i] += a * np.sin(self.omega * t)
            qd[i] = a * self.omega * np.cos(self.omega * t)
            qdd[i] = -a * self.omega**2 * np.sin(self.omega * t)
        return q, qd, qdd


class ReferenceStream:
    """Publishes JointReference at 200 Hz from a thread (the test plays retarget)."""

    def __init__(self, bus, robot: ServoRobot, sine: Sine | None = None) -> None:  # noqa: ANN001
        self.pub = bus.publisher("retarget/reference", JointReference)
        self.names = list(robot.names)
        self.q0 = robot.q_reference
        self.sine = sine or Sine({})
        self.stop = threading.Event()
        self.sent: list[tuple[float, np.ndarray]] = []
        self.paused = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> ReferenceStream:
        assert self.pub.wait_matched(10), "servo does not subscribe to retarget/reference"
        self.t0 = time.monotonic()
        self._thread.start()
        return self

    def _run(self) -> None:
        k = 0
        while not self.stop.is_set():
            t = time.monotonic() - self.t0
            if not self.paused.is_set():
                q, qd, qdd = self.sine.at(self.q0, t)
                self.pub.put(JointReference(header=self.pub.header(), names=self.names, q=q.tolist(),
                                            qd=qd.tolist(), qdd=qdd.tolist()))
                self.sent.append((time.monotonic(), q))
            k += 1
            time.sleep(max(0.0, self.t0 + k * 0.005 - time.monotonic()))

    def close(self) -> None:
        self.stop.set()
        if self._thread.is_alive():
            self._thread.join(2)


@pytest.fixture(scope="session")
def talos() -> ServoRobot:
    """The servo's Talos model (loaded once per session)."""
    from kagami.servo.robot import ServoRobot

    return ServoRobot.load("talos")


@pytest.fixture
def references(bus, talos) -> Iterator:  # noqa: ANN001
    """Factory: ``references(Sine(...))`` starts a 200 Hz reference stream on the bus (closed at teardown)."""
    streams: list[ReferenceStream] = []

    def make(sine: Sine | None = None) -> ReferenceStream:
        s = ReferenceStream(bus, talos, sine)
        streams.append(s)
        return s.start()
    try:
        yield make
    finally:
        for s in streams:
            s.close()
