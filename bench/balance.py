"""Whole-body balance, PARTIAL (the issue's bench/balance.py; no balance controller exists yet).

What it measures today, on the floating-base sim (``--base floating``: stiff leg units holding
half-sitting, no controller) with the default IMU noise:

- ``tilt_err_deg_p99``: the servo's attitude filter (``kagami.servo.attitude``, level calibration
  after 3 s standing) against MuJoCo's torso orientation over 10 s while the torso yaws (±0.4 rad,
  0.3 Hz) and pitches (±0.25 rad, 0.5 Hz);
- ``com_margin_mm_p01``: over the same run, Pinocchio's whole-body CoM inside the support polygon
  (the hull of the sole mesh vertices within 5 mm of the floor, ``kagami.sim.contacts.ground_points``;
  1st percentile, mm);
- ``foot_slip_mm_max``: how far either sole moved on the floor over the run;
- ``push_recovered_pct``: 40 N for 0.2 s on the torso from four directions, back within 10 mm of
  the pelvis' position within 2 s (the stiff legs alone);
- ``fell``: 1 if the pelvis ever tilted beyond 30° or dropped by 0.2 m;
- ``step_ms_p50``: ``kagami.servo.lipm.balance_step`` (pure, unwired), and ``attitude_ms_p50`` one
  filter update.

Not measured (nothing to measure yet): the mocap clips driving the arms, ``hip_err_mm_p50`` (no hip
command). Last line: ``BENCH balance controller=none fell=... com_margin_mm_p01=... ...``.
"""

from __future__ import annotations

import os
import sys
import time

import mujoco
import numpy as np
import pinocchio as pin

from kagami.protocol import Header, JointCommand
from kagami.robot import load_profile
from kagami.servo.attitude import at_rest, tilt_error, update
from kagami.servo.lipm import balance_step, margin, support_polygon, whole_body_com
from kagami.sim.contacts import ground_points
from kagami.sim.core import SimCore, SimSettings
from kagami.sim.model import build_model
from kagami.sim.physics import Simulator

T0 = 100_000_000_000
TICK = 5_000_000
REST_TICKS = 600
MOVE_TICKS = 2000


def _pin_q(sim, model, data) -> np.ndarray:
    q = np.zeros(model.nq)
    base = data.qpos[:7]
    q[:3], q[3:7] = base[:3], [base[4], base[5], base[6], base[3]]
    for j in range(2, model.njoints):
        q[model.idx_qs[j]] = data.qpos[sim.model.jnt_qposadr[sim.model.joint(model.names[j]).id]]
    return q


def _soles(sim, data) -> tuple[np.ndarray, np.ndarray]:
    m = sim.model
    return tuple(data.xpos[m.body(n).id, :2].copy() for n in ("leg_left_6_link", "leg_right_6_link"))


def torso_run(sim, model) -> dict[str, float]:
    """Tilt errors, CoM margins, sole slip and fall over the scripted torso motion."""
    core = SimCore(sim, SimSettings(command_timeout_s=100.0))
    d, m, site = core.sim.data, sim.model, sim.imu.site
    pdata = model.createData()
    rest = [core.tick(T0 + k * TICK).imu for k in range(REST_TICKS)]
    att = at_rest([s.gyro for s in rest[REST_TICKS // 2:]], [s.accel for s in rest[REST_TICKS // 2:]],
                  d.site_xmat[site].reshape(3, 3))
    soles0 = _soles(sim, d)
    base = m.body("base_link").id
    z0 = float(d.xpos[base, 2])
    errors, margins, slip, fell, last = [], [], 0.0, False, rest[-1].sample_ns
    w1, w2 = 2 * np.pi * 0.3, 2 * np.pi * 0.5
    for k in range(REST_TICKS, REST_TICKS + MOVE_TICKS):
        now, t = T0 + k * TICK, (k - REST_TICKS) * TICK / 1e9
        core.handle(JointCommand(header=Header(stamp_ns=now, wall_ns=now, source="bench", seq=k),
                                 names=["torso_1_joint", "torso_2_joint"],
                                 position=[0.4 * np.sin(w1 * t), 0.25 * np.sin(w2 * t)],
                                 velocity=[0.4 * w1 * np.cos(w1 * t), 0.25 * w2 * np.cos(w2 * t)]), now)
        imu = core.tick(now).imu
        att = update(att, imu.gyro, imu.accel, (imu.sample_ns - last) / 1e9)
        last = imu.sample_ns
        errors.append(np.degrees(tilt_error(att.quat, d.site_xmat[site].reshape(3, 3))))
        if k % 4 == 0:  # every 20 ms (the footprint costs a few ms on a slow machine)
            mujoco.mj_forward(m, d)
            points = ground_points(sim, d)
            com = whole_body_com(model, pdata, _pin_q(sim, model, d))
            margins.append(margin(support_polygon(points), com) * 1e3 if len(points) >= 3 else -np.inf)
        slip = max(slip, *(float(np.linalg.norm(a - b)) for a, b in zip(_soles(sim, d), soles0)))
        fell |= d.xmat[base][8] < np.cos(np.radians(30.0)) or z0 - d.xpos[base, 2] > 0.2
    return {"tilt_p99": float(np.percentile(errors, 99)), "margin_p01": float(np.percentile(margins, 1)),
            "slip_mm": slip * 1e3, "fell": float(fell)}


def push_recovered(sim) -> float:
    ok = 0
    dirs = ((40.0, 0, 0), (-40.0, 0, 0), (0, 40.0, 0), (0, -40.0, 0))
    for force in dirs:
        s = Simulator(sim)
        s.set_targets(sim.reference, np.zeros(len(sim.joints)))
        s.advance(1000)
        b = sim.model.body("base_link").id
        start = s.data.xpos[b].copy()
        s.push("torso_2_link", np.array(force), np.zeros(3), 0.2)
        s.advance(2000)
        ok += bool(np.linalg.norm(s.data.xpos[b] - start) < 0.010)
    return 100.0 * ok / len(dirs)


def step_timing(sim, model) -> tuple[float, float]:
    poly = np.array([[-0.047, 0.117], [-0.047, -0.117], [0.059, -0.116], [0.058, 0.116]])
    com = np.array([-0.006, 0.0, 0.87])
    ts = []
    for k in range(3000):
        a = time.perf_counter()
        balance_step(com, np.array([0.3 * np.sin(k), 0.1, 0.0]), [0.0, 0.0], poly)
        ts.append(time.perf_counter() - a)
    from kagami.servo.attitude import Attitude

    att, ta = Attitude(np.array([1.0, 0, 0, 0]), np.zeros(3)), []
    for _ in range(3000):
        a = time.perf_counter()
        att = update(att, np.array([0.01, 0.0, 0.0]), np.array([0.0, 0.1, 9.8]), 0.005)
        ta.append(time.perf_counter() - a)
    return float(np.median(ts) * 1e3), float(np.median(ta) * 1e3)


def main() -> int:
    profile = load_profile("talos")
    sim = build_model(profile, base="floating")
    model = pin.buildModelFromUrdf(str(profile.urdf_path), pin.JointModelFreeFlyer())
    t0 = time.perf_counter()
    run = torso_run(sim, model)
    pushes = push_recovered(sim)
    step_ms, att_ms = step_timing(sim, model)
    print(f"talos floating base, stiff leg units, no balance controller; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores; {time.perf_counter() - t0:.0f} s")
    print(f"torso script {MOVE_TICKS * TICK / 1e9:.0f} s: tilt error p99 {run['tilt_p99']:.2f} deg, CoM margin p01 "
          f"{run['margin_p01']:.1f} mm, sole slip max {run['slip_mm']:.2f} mm, fell {int(run['fell'])}")
    print(f"BENCH balance controller=none fell={int(run['fell'])} com_margin_mm_p01={run['margin_p01']:.1f} "
          f"foot_slip_mm_max={run['slip_mm']:.2f} tilt_err_deg_p99={run['tilt_p99']:.2f} "
          f"push_recovered_pct={pushes:.0f} step_ms_p50={step_ms:.3f} attitude_ms_p50={att_ms:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
