"""Real-time factor of the sim: Talos upper body, 1 kHz physics, position control units.

Steps the same core the service runs (targets set every 5 ms from a moving command, as at 200 Hz,
self-collision pairs on), free-running, for several runs; prints the median and spread.
``rtf`` is simulated time over wall time (what a user sees, so it drops when other processes share
the cores); ``rtf_cpu`` is simulated time over this process's CPU time (the capacity of one free
core). Last line: ``BENCH sim rtf=<median> rtf_cpu=... rtf_min=... rtf_scene=... step_us_p50=...``.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from kagami.robot import load_profile
from kagami.sim.command import CommandState, validate_command
from kagami.sim.model import build_model
from kagami.sim.physics import Simulator

SIM_SECONDS = 3.0
RUNS = 5
TICK_STEPS = 5  # 200 Hz command/state tick at 1 kHz physics


def run(sim, seconds: float) -> tuple[float, np.ndarray, float]:
    s = Simulator(sim)
    cmd = CommandState(sim, timeout_s=1e9)
    names = [n for n in sim.joints if n.startswith("arm_")]
    base = np.array([sim.reference[sim.index(n)] for n in names])
    ticks = int(seconds * 1000 / TICK_STEPS)
    per_tick = np.empty(ticks)
    t0 = time.perf_counter()
    c0 = time.process_time()
    for k in range(ticks):
        a = time.perf_counter()
        t = k * TICK_STEPS * s.dt
        q = base + 0.3 * np.sin(2 * np.pi * 0.5 * t)
        cmd.apply(validate_command(sim, names, q.tolist(), None), t)
        cmd.check(t, s.state()[0])
        s.set_targets(cmd.position, cmd.velocity)
        s.advance(TICK_STEPS)
        s.state()
        per_tick[k] = time.perf_counter() - a
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return s.time / wall, per_tick / TICK_STEPS * 1e6, s.time / cpu


def main() -> int:
    profile = load_profile("talos")
    sim = build_model(profile)
    scene = build_model(profile, scene=True)
    rtfs, steps, cpus = [], [], []
    for _ in range(RUNS):
        rtf, us, cpu = run(sim, SIM_SECONDS)
        rtfs.append(rtf)
        steps.append(us)
        cpus.append(cpu)
    rtf_scene = [run(scene, SIM_SECONDS)[0] for _ in range(3)]
    us = np.concatenate(steps)
    med = float(np.median(rtfs))
    print(f"talos upper body, {len(sim.joints)} units, {len(sim.self_pairs)} self-collision pairs, dt=1 ms")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"rtf per run: {', '.join(f'{r:.1f}' for r in rtfs)}  median {med:.1f}x real time")
    print(f"rtf per CPU second: {', '.join(f'{r:.1f}' for r in cpus)}  median {np.median(cpus):.1f}")
    print(f"per physics step (incl. command handling), us: p50 {np.percentile(us, 50):.1f}  "
          f"p90 {np.percentile(us, 90):.1f}  p99 {np.percentile(us, 99):.1f}")
    print(f"with scene (table, objects, bin): rtf median {np.median(rtf_scene):.1f}")
    print(f"BENCH sim rtf={med:.1f} rtf_cpu={np.median(cpus):.1f} rtf_min={min(rtfs):.1f} rtf_scene={np.median(rtf_scene):.1f} "
          f"step_us_p50={np.percentile(us, 50):.1f} step_us_p99={np.percentile(us, 99):.1f} "
          f"pairs={len(sim.self_pairs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
