"""``kagami servo ...``: servo tools. ``kagami servo identify`` identifies the position control
units of a running robot (or the sim) through the normal keys and writes the parameter file the
servo loads (paper Section VIII: the transformer "has to be identified previously").

Procedure: wait for ``robot/state``; hold the current posture for ``--settle`` s; excite every
servo joint at once with independent random steps of position offset and velocity command
(:func:`kagami.servo.identify.excitation`), one command per received state; pair every state with
the command in effect — exactly, by the command trace the robot's state carries as its header
origin, or else by arrival/send time keeping only states preceded by ``--window`` s of a constant
command (:func:`pair_samples`); hold the start posture again; fit each joint
(:func:`kagami.servo.identify.fit_unit`) on the measured actuator torque. ``--compare-profile``
prints the profile's actuator values beside the fit (for checking against a sim; never used by the
fit).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from kagami.protocol import JointCommand, JointState
from kagami.robot import default_params_path
from kagami.runtime import EXIT_ERROR, EXIT_OK, EXIT_USAGE, Node
from kagami.runtime import config as cfgmod

from .identify import excitation, fit_unit
from .robot import ServoRobot


class StateInbox:
    """Received robot states, handed to the identification loop one at a time."""

    def __init__(self) -> None:
        self._items: deque[tuple[JointState, int]] = deque(maxlen=256)
        self._cond = threading.Condition()

    def add(self, msg: JointState) -> None:
        with self._cond:
            self._items.append((msg, time.monotonic_ns()))
            self._cond.notify_all()

    def next(self, timeout: float) -> tuple[JointState, int] | None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while not self._items:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            return self._items.popleft()

    def drain(self) -> list[tuple[JointState, int]]:
        with self._cond:
            items = list(self._items)
            self._items.clear()
            return items


Command = tuple[int, int, np.ndarray, np.ndarray, bool]
"""(send time ns, header seq, position, velocity, is an excitation command)."""
State = tuple[int, object, np.ndarray, np.ndarray, np.ndarray]
"""(receive time ns, header origin, q, q̇, τ)."""


def pair_samples(commands: list[Command], states: list[State], source: str, window_ns: int) -> list[tuple[np.ndarray, ...]]:
    """Pair each state with the command in effect when it was measured.

    Exact when the robot stamps its state with the trace of the command it was applying (header
    origin = our command's source and seq, as the sim does). Otherwise by time on this host's
    clock: a state received at t is used only when every command sent in [t − window, t] is the
    same, so whichever of them the robot applied, it is that one. Only excitation commands count.
    """
    by_seq = {c[1]: c for c in commands}
    send_t = np.array([c[0] for c in commands])
    rows = []
    for t, origin, q, qd, tau in states:
        if origin is not None and getattr(origin, "source", None) == source:
            ref = by_seq.get(origin.seq)  # type: ignore[attr-defined]
            if ref is not None and ref[4]:
                rows.append((ref[2], ref[3], q, qd, tau))
            continue
        hi = int(np.searchsorted(send_t, t, side="right")) - 1
        lo = int(np.searchsorted(send_t, t - window_ns, side="left")) - 1
        if lo < 0 or hi < 0 or not commands[hi][4]:
            continue
        ref = commands[hi]
        if all(np.array_equal(commands[j][2], ref[2]) and np.array_equal(commands[j][3], ref[3])
               for j in range(lo, hi)):
            rows.append((ref[2], ref[3], q, qd, tau))
    return rows


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kagami servo", description="Servo tools.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    ident = sub.add_parser("identify", help="identify the robot's position control units and write the parameter file",
                           description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ident.add_argument("--profile", default="",
                       help="robot profile (name or .toml path) [default: the --robot namespace]")
    ident.add_argument("--out", default="", help="parameter file to write [default: robot/kagami/robot/params/<profile>.json]")
    ident.add_argument("--duration", type=float, default=10.0, help="excitation length, s [default: 10]")
    ident.add_argument("--amplitude", type=float, default=0.08, help="position step amplitude, rad [default: 0.08]")
    ident.add_argument("--velocity", type=float, default=0.4, help="velocity command amplitude, rad/s [default: 0.4]")
    ident.add_argument("--hold", type=float, default=0.06, help="hold time of each step, s [default: 0.06]")
    ident.add_argument("--settle", type=float, default=0.5, help="hold before and after the excitation, s [default: 0.5]")
    ident.add_argument("--seed", type=int, default=0, help="random seed of the excitation [default: 0]")
    ident.add_argument("--window", type=float, default=0.012,
                       help="a state is used only if the command was constant this long before it, s [default: 0.012]")
    ident.add_argument("--wait", type=float, default=10.0, help="how long to wait for the robot state, s [default: 10]")
    ident.add_argument("--rate", type=float, default=200.0, help="expected robot state rate, Hz [default: 200]")
    ident.add_argument("--compare-profile", action="store_true",
                       help="print the profile's actuator parameters beside the fit (sim check)")
    cfgmod.add_arguments(ident, cfgmod.CommonConfig, group="connection options")
    return parser


def _node(common: cfgmod.CommonConfig) -> Node:
    if not common.service_id:
        common = cfgmod.CommonConfig(**{**common.__dict__, "service_id": f"cli-servo-identify-{os.getpid()}"})
    return Node("cli-servo-identify", common, announce=False, principal="servo")


def _positions(msg: JointState, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    index = {n: i for i, n in enumerate(msg.names)}
    missing = [n for n in names if n not in index]
    if missing:
        raise ValueError(f"robot state lacks joints: {', '.join(missing)}")
    ix = [index[n] for n in names]
    return np.asarray(msg.q)[ix], np.asarray(msg.qd)[ix], np.asarray(msg.tau)[ix]


def run_identify(node: Node, robot: ServoRobot, args: argparse.Namespace, out: Path) -> int:
    names = list(robot.names)
    inbox = StateInbox()
    node.subscribe("robot/state", JointState, inbox.add)
    pub = node.publisher("robot/command", JointCommand)
    first = inbox.next(args.wait)
    if first is None:
        print(f"kagami servo identify: no robot state on kagami/{node.robot}/robot/state within {args.wait:g} s "
              "(is the sim or robot running? is --robot right?)", file=sys.stderr)
        return EXIT_ERROR
    if not pub.wait_matched(10.0):
        print("kagami servo identify: nobody subscribes to robot/command", file=sys.stderr)
        return EXIT_ERROR
    q0, _, _ = _positions(first[0], names)
    lim = robot.limits()
    ex = excitation(q0, lim.q_min, lim.q_max, amplitude=args.amplitude, velocity=args.velocity, hold_s=args.hold,
                    duration_s=args.duration, rate_hz=args.rate, seed=args.seed)
    settle = int(round(args.settle * args.rate))
    zeros = np.zeros(len(names))
    plan_q = np.vstack([np.tile(q0, (settle, 1)), ex.q_c, np.tile(q0, (settle, 1))])
    plan_qd = np.vstack([np.tile(zeros, (settle, 1)), ex.qd_c, np.tile(zeros, (settle, 1))])
    excite = np.zeros(len(plan_q), dtype=bool)
    excite[settle:settle + len(ex.q_c)] = True
    inbox.drain()
    commands: list[Command] = []
    states: list[State] = []
    print(f"identifying {len(names)} joints: {args.duration:.0f} s of excitation ...", file=sys.stderr)
    for k in range(len(plan_q)):
        got = inbox.next(2.0)
        if got is None:
            print("kagami servo identify: robot state stopped arriving", file=sys.stderr)
            return EXIT_ERROR
        batch = [got, *inbox.drain()]
        for msg, recv in batch:
            q, qd, tau = _positions(msg, names)
            states.append((recv, msg.header.origin, q, qd, tau))
        header = pub.header()  # no origin: the robot's state then carries this command's own trace
        pub.put(JointCommand(header=header, names=names, position=plan_q[k].tolist(), velocity=plan_qd[k].tolist()))
        commands.append((time.monotonic_ns(), header.seq, plan_q[k], plan_qd[k], bool(excite[k])))
    rows = pair_samples(commands, states, node.service_id, int(args.window * 1e9))
    if len(rows) < 100:
        print(f"kagami servo identify: only {len(rows)} usable samples", file=sys.stderr)
        return EXIT_ERROR
    qc, qdc, qs, qds, taus = (np.array(x) for x in zip(*rows))
    try:
        fit = fit_unit(names, qc, qdc, qs, qds, taus,
                       meta={"profile": robot.profile.name, "samples": len(rows), "duration_s": args.duration,
                             "amplitude_rad": args.amplitude, "velocity_rad_s": args.velocity, "hold_s": args.hold,
                             "seed": args.seed, "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    except ValueError as exc:
        print(f"kagami servo identify: {exc}", file=sys.stderr)
        return EXIT_ERROR
    fit.save(out)
    _report(fit, robot, args.compare_profile)
    print(f"wrote {out} ({len(rows)} samples)", file=sys.stderr)
    return EXIT_OK


def _report(fit, robot: ServoRobot, compare: bool) -> None:  # noqa: ANN001
    head = f"{'joint':22s} {'kp':>9s} {'kd':>8s} {'kf':>8s} {'tau_max':>8s} {'rms':>6s}"
    if compare:
        head += f"   {'true kp':>8s} {'true kv':>8s} {'true tau':>8s}  {'kp err':>6s} {'kv err':>6s}"
    print(head)
    errs = []
    for i, n in enumerate(fit.names):
        line = (f"{n:22s} {fit.kp[i]:9.1f} {fit.kd[i]:8.2f} {fit.kf[i]:8.2f} {fit.tau_max[i]:8.1f} "
                f"{fit.fit_rms[i]:6.3f}")
        if compare:
            a = robot.profile.actuators[n]
            ekp, ekv = fit.kp[i] / a.kp_position - 1, fit.kd[i] / a.kv_velocity - 1
            errs.append((abs(ekp), abs(ekv)))
            line += (f"   {a.kp_position:8.1f} {a.kv_velocity:8.2f} {a.torque_limit:8.1f}  {100 * ekp:+5.1f}% "
                     f"{100 * ekv:+5.1f}%")
        print(line)
    if errs:
        e = np.array(errs)
        print(f"IDENTIFY kp_err_pct_max={100 * e[:, 0].max():.1f} kv_err_pct_max={100 * e[:, 1].max():.1f}")


def identify_main(args: argparse.Namespace) -> int:
    common = cfgmod.build(cfgmod.CommonConfig, args, os.environ, "KAGAMI")
    try:
        robot = ServoRobot.load(args.profile or common.robot)
    except ValueError as exc:
        print(f"kagami servo identify: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if not (args.duration > 0 and args.amplitude > 0 and args.hold > 0 and args.rate > 0):
        print("kagami servo identify: --duration, --amplitude, --hold and --rate must be positive", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out) if args.out else default_params_path(robot.profile.name)
    node = _node(common)
    try:
        return run_identify(node, robot, args, out)
    except KeyboardInterrupt:
        return EXIT_ERROR
    finally:
        node.close()


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    if args.command == "identify":
        return identify_main(args)
    parser.print_help(sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
