"""Faults and the safety path, measured (issue 18): e-stop latency under load, e-stop kept across a
servo SIGKILL and restart, the servo's reaction to SIGKILL/SIGSTOP of its upstream and of the robot,
recovery, command steps, and fuzzing of the servo's inputs.

Real processes on an isolated Zenoh bus: the sim, the servo and an upstream reference source
(``tests/servo/ref_source.py``, a stand-in retarget process publishing 200 Hz references).

* ``estop_ms``: an e-stop published by this process (normal priority) → the servo's ServoStatus
  saying ``estop`` received here, while ``--busy`` CPU busy loops load the machine
  (``estop_servo_ms``: the same up to the status' own stamp, without this process's own delivery
  delay); ``estop_button_ms``: published by an e-stop button process started real-time (as a
  button's process should be; ``tests/support/estop_button.py``) → the status' stamp, which
  measures the servo's safety path without the loaded sender's own scheduling; ``--trials`` in all.
* ``estop_lost``: e-stop, SIGKILL of the servo, restart: the new servo must report ``estop`` and
  command one posture (``--kills`` times).
* ``hold_ms``: SIGKILL or SIGSTOP of the upstream → the first command of the run that tracks the
  last reference only (header origins): the servo holds it from there.
* ``halt_ms``: SIGKILL or SIGSTOP of the upstream → the servo's status ``halted`` (its stamp);
  ``recover_s``: the upstream back (restarted or SIGCONT) → tracking again, the operator's resume
  included. ``sim_halt_ms``: SIGSTOP of the sim → halted on the stale robot state.
* ``cmd_jump_rad_max``: the largest per-tick step of every robot/command over the whole run.
* ``fuzz_msgs``: malformed payloads sent to the servo's four input keys (``support.fuzz``);
  ``crashes``: services that exited; ``fuzz_uncounted``: refused payloads missing from the servo's
  ``decode_errors`` counters.
* ``partition_halt_ms``: two hosts made of network namespaces (``support.netns``; root or
  CAP_NET_ADMIN): the stand-in retarget on host ``a``; the router, servo and sim on host ``b``. Every
  packet on the a–b link dropped → the servo's status ``halted`` (its stamp), counted from the
  arrival here of the last reference that crossed the link (through b's router, as it reaches the
  servo: the moment the stream fell silent; the servo holds that reference from then on); ``partition_recover_s``: link healed → tracking again, the operator's
  resume included; ``--partitions`` trials, each longer than the 2 s lease, each from steady
  tracking (a trial whose halt has another reason — a robot state starved on the loaded machine
  — counts in recovery, not in ``partition_halt_ms``). Then 5 s of a lossy,
  slow link (5 % loss each way; netem delay where the kernel has it, else a rate limit): its
  largest command step is in ``cmd_jump_rad_max``. ``na`` where namespaces cannot be built.
* ``router_halt_ms``: sim, servo and the stand-in retarget as Zenoh clients of a router process on
  loopback (compose's deployment); SIGKILL of the router → the servo's ``mode halted`` log line (the
  bench is cut off from the bus too); ``router_rejoin_s``: the router restarted on the same
  endpoint → the servo's status received again (every client rejoined by itself, still halted);
  ``router_resume_s``: the operator's resume → tracking. ``--router-kills`` trials.
* ``unauthorized_accepted``: the probe of ``bench/trust.py`` (``support.trust_probe``) against a
  secure router (``kagami certs`` credentials, mutual TLS, the ACL from the key table): (key,
  principal) pairs the table does not allow that reached a subscriber, bad logins included.

    .venv/bin/python bench/faults.py [--trials 12] [--busy 2] [--fuzz-n 1000] [--partitions 3] [--router-kills 2] [--full]

``--full``: 40 e-stop trials, 3 kills, 10^4 fuzz payloads per key, 10 partitions, 5 router kills. Last line:
``BENCH faults kills=... estop_lost=... estop_ms_p99_loaded=... halt_ms_p99=... recover_s_p99=...
cmd_jump_rad_max=... partition_halt_ms=... partition_recover_s=... router_halt_ms=... router_rejoin_s=...
router_resume_s=... fuzz_msgs=... crashes=... unauthorized_accepted=...``.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import msgspec
import numpy as np

from kagami.protocol import BY_NAME, JointCommand, JointReference, ServiceHealth, ServoCommand, ServoStatus
from kagami.protocol.examples import example

TESTS = Path(__file__).resolve().parents[1] / "tests"
sys.path.insert(0, str(TESTS))  # the test support package
from support.commands import max_step  # noqa: E402
from support.fuzz import must_fail, payloads  # noqa: E402
from support.harness import Collector, ServiceProcess, TestBus, free_port  # noqa: E402
from support.netns import unavailable  # noqa: E402
from support.netns import host_args  # noqa: E402
from support.operator import steady_tracking  # noqa: E402
from support.router import RouterProcess  # noqa: E402
from support.servo_log import mode_changes  # noqa: E402
from support.split_stack import SplitStack  # noqa: E402
from support.trust_probe import probe_unauthorized  # noqa: E402

from kagami.runtime.certs import make_credentials  # noqa: E402

SERVO = ("--state-timeout-s", "0.5", "--ref-timeout-s", "0.1")
FUZZ_KEYS = {"retarget/reference": "JointReference", "robot/state": "JointState", "hands/command": "HandCommand",
             "servo/command": "ServoCommand"}
"""The servo's input keys and their message types."""


class Button:
    """The operator's e-stop button, its own process (``tests/support/estop_button.py``), started
    under SCHED_FIFO where permitted (``realtime``) as an e-stop button's process should be."""

    def __init__(self, bus: TestBus, *, realtime: bool) -> None:
        def favour() -> None:
            if realtime:
                try:
                    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(30))
                except (PermissionError, AttributeError, OSError):
                    pass
        self.proc = subprocess.Popen([sys.executable, str(TESTS / "support" / "estop_button.py"), *bus.client_args()],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True, preexec_fn=favour, start_new_session=True)
        assert self.proc.stdout is not None
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError("e-stop button found no servo")

    def press(self, action: str) -> int:
        """Publish ``action``; the button's monotonic clock just before its put, ns."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(action + "\n")
        self.proc.stdin.flush()
        return int(self.proc.stdout.readline().split()[2])

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(5)


class Upstream:
    """The stand-in retarget process (a real process publishing references)."""

    def __init__(self, bus: TestBus) -> None:
        self.bus = bus
        self.proc: subprocess.Popen | None = None
        self.start()

    def start(self) -> None:
        self.proc = subprocess.Popen([sys.executable, str(TESTS / "servo" / "ref_source.py"), *self.bus.client_args()],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)

    def signal(self, sig: int) -> None:
        assert self.proc is not None
        self.proc.send_signal(sig)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


def hold_start(commands: list[JointCommand], halt_ns: int) -> int | None:
    """When the servo began holding the last reference: the stamp of the first command of the final
    run of commands (before the halt) that all track one and the same reference (header origin)."""
    before = [c for c in commands if c.header.stamp_ns < halt_ns and c.header.origin is not None]
    if not before:
        return None
    last = before[-1].header.origin
    i = len(before) - 1
    while i > 0 and before[i - 1].header.origin == last:
        i -= 1
    return before[i].header.stamp_ns if i < len(before) - 1 else None


def p99(values: list[float]) -> float:
    return float(np.percentile(values, 99)) if values else float("nan")


class Bench:
    def __init__(self, bus: TestBus) -> None:
        self.bus = bus
        self.status: Collector[ServoStatus] = bus.collect("servo/status", ServoStatus)
        self.commands: Collector[JointCommand] = bus.collect("robot/command", JointCommand)
        self.health: Collector[ServiceHealth] = bus.collect("health/servo", ServiceHealth)
        self.pub = bus.publisher("servo/command", ServoCommand)
        self.references: Collector[JointReference] = bus.collect("retarget/reference", JointReference)
        self.cmd_log: Collector[JointCommand] = bus.collect("robot/command", JointCommand)
        self.holds: list[float] = []
        self.kills = 0
        self.steps: dict[str, float] = {}
        self.reasons: list[str] = []

    def send(self, action: str) -> int:
        t0 = time.monotonic_ns()
        self.pub.put(ServoCommand(header=self.pub.header(), action=action, reason="bench"))
        return t0

    def tracking(self, timeout: float = 30.0) -> None:
        """Resume until tracking (an e-stop needs a reset first)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            last = self.status.messages[-1] if self.status.messages else None
            if last is not None and last.mode == "tracking":
                return
            if last is not None and last.mode == "estop":
                self.send("reset")
            self.send("resume")
            try:
                self.status.wait_for(lambda m: m.mode == "tracking", 2.0)
            except TimeoutError:
                continue
        raise TimeoutError("servo not tracking")

    def take_steps(self, phase: str) -> None:
        """The largest per-tick command step of the commands collected since the last call."""
        cmds = list(self.commands.messages)
        self.commands.clear()
        self.steps[phase] = max(self.steps.get(phase, 0.0), max_step(cmds))

    def estop_trial(self, button: Button | None = None) -> tuple[float, float]:
        """(ms until this process saw the status, ms until the status' own stamp), from the put."""
        self.status.clear()
        t0 = button.press("estop") if button is not None else self.send("estop")
        m = self.status.wait_for(lambda m: m.mode == "estop", 30)
        received = (time.monotonic_ns() - t0) / 1e6
        return received, (m.header.stamp_ns - t0) / 1e6

    def halt_after(self, sig_fn, back_fn, *, restarted: bool = False) -> tuple[float, float]:  # noqa: ANN001
        """(halt_ms, recover_s) of one upstream fault: the halt's stamp after the signal; tracking
        again after the service is back (SIGCONT; or, ``restarted``, its first reference)."""
        self.status.clear()
        self.cmd_log.clear()
        t0 = time.monotonic_ns()
        sig_fn()
        m = self.status.wait_for(lambda m: m.mode == "halted", 30)
        self.reasons.append(m.reason)
        halt_ms = (m.header.stamp_ns - t0) / 1e6
        hold = hold_start(list(self.cmd_log.messages), m.header.stamp_ns)
        if hold is not None:
            self.holds.append((hold - t0) / 1e6)
        time.sleep(0.5)
        self.references.clear()
        t1 = time.monotonic_ns()
        back_fn()
        if restarted:
            t1 = self.references.wait_for(lambda r: r.header.stamp_ns > t1, 60).header.stamp_ns
        self.tracking(60)
        return halt_ms, (time.monotonic_ns() - t1) / 1e9


def unauthorized_accepted() -> tuple[int, str]:
    """The trust probe against a secure router of its own: (unauthorized pairs received, summary)."""
    with tempfile.TemporaryDirectory() as tmp:
        creds = Path(tmp)
        make_credentials(creds)
        endpoint = f"tls/127.0.0.1:{free_port()}"
        router = RouterProcess("--credentials", str(creds), "--listen", endpoint)
        try:
            router.wait_output(f"router listening on {endpoint}")
            r = probe_unauthorized(endpoint, creds)
        finally:
            router.stop()
    return r.accepted, f"owners blocked {r.blocked}, bad logins refused {r.refused}/3"


def resume_until_tracking(status: Collector[ServoStatus], pub, timeout: float = 60.0) -> None:  # noqa: ANN001
    """The operator's resume, repeated every 2 s until the servo's newest status is ``tracking``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if status.messages and status.messages[-1].mode == "tracking":
            return
        pub.put(ServoCommand(header=pub.header(), action="resume", reason="bench"))
        try:
            status.wait_for(lambda m: m.mode == "tracking", 2.0)
        except TimeoutError:
            continue
    raise TimeoutError("servo not tracking")


def partitions(n: int) -> tuple[list[float], list[float], float, str]:
    """(halt ms, recover s) of ``n`` partitions of a two-host stack, the largest command step over
    them and a lossy link, and what the lossy link was."""
    with SplitStack() as split:
        bus = split.bus
        assert bus is not None
        split.start("sim", "b", wait=60)
        split.start("servo", "b", SERVO, wait=60)
        status = bus.collect("servo/status", ServoStatus)
        arrivals: list[int] = []  # when each reference reached this process (as it reaches the servo: via b's router)
        bus.node.subscribe("retarget/reference", JointReference, lambda _m: arrivals.append(time.monotonic_ns()))
        commands = bus.collect("robot/command", JointCommand)
        pub = bus.publisher("servo/command", ServoCommand)
        assert pub.wait_matched(30)
        split.ref_source("a")

        resume_until_tracking(status, pub, 120)
        time.sleep(1.0)
        commands.clear()
        halts, recovers, steps, reasons = [], [], [], []

        def resume() -> None:
            pub.put(ServoCommand(header=pub.header(), action="resume", reason="bench"))

        for _ in range(n):
            steady_tracking(status, resume)  # the halt below is the partition's, not a hiccup's before it
            status.clear()
            arrivals.clear()
            split.hosts.partition()
            committed = time.monotonic_ns()  # both drop rules in place (the link went silent before)
            halt = status.wait_for(lambda m: m.mode == "halted", 30)
            reasons.append(f"{halt.reason} ({(halt.header.stamp_ns - committed) / 1e6:.0f} ms after the rules)")
            crossed = [t for t in list(arrivals) if t < halt.header.stamp_ns]
            if halt.reason == "reference stale" and crossed:  # else a halt of its own (a starved robot state)
                halts.append((halt.header.stamp_ns - max(crossed)) / 1e6)
            time.sleep(2.5)  # past the lease: host a's session is cut
            t1 = time.monotonic_ns()
            split.hosts.heal()
            resume_until_tracking(status, pub)
            recovers.append((time.monotonic_ns() - t1) / 1e9)
            time.sleep(1.2)  # the resume blend
            steps.append(max_step(list(commands.messages)))
            commands.clear()
        what = split.hosts.degrade(5.0)
        time.sleep(5.0)
        split.hosts.heal()
        resume_until_tracking(status, pub)
        time.sleep(1.2)
        steps.append(max_step(list(commands.messages)))
    print(f"partition halts: {reasons}")
    return halts, recovers, max(steps), what


def router_restarts(n: int) -> tuple[list[float], list[float], list[float], float]:
    """(halt ms, rejoin s, resume s) of ``n`` SIGKILLs and restarts of the router of a client-mode
    stack, and the largest command step after them."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    routers = [RouterProcess("--listen", endpoint)]
    routers[0].wait_output(f"router listening on {endpoint}")
    bus = TestBus(router=endpoint)
    joins = host_args(endpoint)
    procs: list[ServiceProcess] = []
    upstream = None
    halts, rejoins, resumes, steps = [], [], [], [0.0]
    try:
        procs.append(ServiceProcess(bus, "sim", bus_args=joins).wait_alive(60))
        servo = ServiceProcess(bus, "servo", SERVO, bus_args=joins).wait_alive(60)
        procs.append(servo)
        upstream = subprocess.Popen([sys.executable, str(TESTS / "servo" / "ref_source.py"), *joins],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        status = bus.collect("servo/status", ServoStatus)
        commands = bus.collect("robot/command", JointCommand)
        pub = bus.publisher("servo/command", ServoCommand)
        assert pub.wait_matched(30)
        resume_until_tracking(status, pub, 120)
        time.sleep(1.0)
        def resume() -> None:
            pub.put(ServoCommand(header=pub.header(), action="resume", reason="bench"))

        for _ in range(n):
            steady_tracking(status, resume)  # the halt below is the router's, not a hiccup's before it
            killed = time.time()
            routers[-1].kill()
            time.sleep(2.5)  # past the 2 s lease
            status.clear()
            routers.append(RouterProcess("--listen", endpoint))
            routers[-1].wait_output(f"router listening on {endpoint}", 60)
            back = time.monotonic()
            status.wait_for(lambda m: True, 60)
            rejoins.append(time.monotonic() - back)
            after = [t for t, mode, _ in mode_changes(servo.output()) if t >= killed - 0.01 and mode == "halted"]
            if after:
                halts.append((after[0] - killed) * 1e3)
            commands.clear()
            resumed = time.monotonic()
            resume_until_tracking(status, pub)
            resumes.append(time.monotonic() - resumed)
            time.sleep(1.2)  # the resume blend
            steps.append(max_step(list(commands.messages)))
    finally:
        if upstream is not None:
            upstream.kill()
            upstream.wait(5)
        for p in procs:
            p.stop()
        bus.close()
        for r in routers:
            r.stop()
    return halts, rejoins, resumes, max(steps)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=12,
                        help="loaded e-stop trials (half from this process, half from the button process)")
    parser.add_argument("--busy", type=int, default=2, help="CPU busy loops during the e-stop trials")
    parser.add_argument("--kills", type=int, default=1, help="e-stop + servo SIGKILL + restart cycles")
    parser.add_argument("--fuzz-n", type=int, default=1000, help="malformed payloads per servo input key")
    parser.add_argument("--no-rt-button", action="store_true",
                        help="start the e-stop button process without real-time priority")
    parser.add_argument("--partitions", type=int, default=3, help="network partitions of a two-host stack")
    parser.add_argument("--router-kills", type=int, default=2, help="SIGKILLs and restarts of a client stack's router")
    parser.add_argument("--full", action="store_true", help="40 trials, 3 kills, 10^4 fuzz payloads per key, 10 partitions")
    args = parser.parse_args()
    if args.full:
        args.trials, args.kills, args.fuzz_n = max(args.trials, 40), max(args.kills, 3), max(args.fuzz_n, 10_000)
        args.partitions, args.router_kills = max(args.partitions, 10), max(args.router_kills, 5)

    # the two-host partitions and the trust probe first, each with its own processes (gone before the
    # main stack starts: nothing of theirs loads its measurements)
    reason = unavailable()
    if reason is None and args.partitions > 0:
        part_halts, part_recovers, part_jump, lossy = partitions(args.partitions)
    else:
        part_halts, part_recovers, part_jump, lossy = [], [], 0.0, f"not measured: {reason or 'no trials'}"
    r_halts, r_rejoins, r_resumes, r_jump = router_restarts(args.router_kills) if args.router_kills > 0 else ([], [], [], 0.0)
    unauthorized, trust_summary = unauthorized_accepted()

    bus = TestBus()
    procs: list[ServiceProcess] = []
    upstream: Upstream | None = None
    button: Button | None = None
    busy: list[subprocess.Popen] = []
    crashes = 0
    try:
        sim = ServiceProcess(bus, "sim").wait_alive(60)
        servo = ServiceProcess(bus, "servo", SERVO).wait_alive(60)
        procs += [sim, servo]
        b = Bench(bus)
        assert b.pub.wait_matched(30)
        upstream = Upstream(bus)
        button = Button(bus, realtime=not args.no_rt_button)
        b.status.wait_for(lambda m: m.mode == "tracking", 60)
        time.sleep(1.0)
        b.take_steps("start")
        time.sleep(3.0)
        b.take_steps("tracking")

        # 1. the e-stop under load
        busy = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(args.busy)]
        time.sleep(1.0)
        received, at_servo, from_button = [], [], []
        for i in range(args.trials):
            # the same trial from this (normal priority) process and from the favoured button process
            r, s = b.estop_trial(button if i % 2 else None)
            if i % 2:
                from_button.append(s)
            else:
                received.append(r)
                at_servo.append(s)
            b.take_steps("estop")
            b.tracking()
            time.sleep(0.3)
            b.take_steps("resume")
        for p in busy:
            p.kill()
            p.wait()
        busy = []

        # 2. the e-stop kept across a SIGKILL and restart of the servo
        lost = 0
        for _ in range(args.kills):
            b.estop_trial()
            servo.kill()
            b.kills += 1
            bus.wait_alive("servo", False, 30)
            b.take_steps("estop")
            b.status.clear()
            procs.remove(servo)
            servo = ServiceProcess(bus, "servo", SERVO).wait_alive(60)
            procs.append(servo)
            first = b.status.wait_for(lambda m: m.reason != "waiting for robot state", 60)
            time.sleep(1.0)
            new = list(b.commands.messages)
            b.commands.clear()
            pos = np.array([c.position for c in new]) if new else np.zeros((1, 1))
            still = float(np.max(pos.max(axis=0) - pos.min(axis=0))) < 1e-9
            lost += int(first.mode != "estop" or not still or any(m.mode != "estop" for m in b.status.messages))
            b.tracking(30)
            time.sleep(1.2)
            b.take_steps("resume")

        # 3. upstream and robot faults
        halts, recovers = [], []
        h, r = b.halt_after(lambda: upstream.signal(signal.SIGSTOP), lambda: upstream.signal(signal.SIGCONT))
        halts.append(h)
        recovers.append(r)
        b.take_steps("upstream_stop")

        def kill_upstream() -> None:
            upstream.signal(signal.SIGKILL)
            b.kills += 1

        def restart_upstream() -> None:
            upstream.proc.wait(5)
            upstream.start()
        h, r = b.halt_after(kill_upstream, restart_upstream, restarted=True)
        halts.append(h)
        recovers.append(r)
        time.sleep(1.2)
        b.take_steps("upstream_kill")
        sim_halt, sim_recover = b.halt_after(lambda: sim.signal(signal.SIGSTOP), lambda: sim.signal(signal.SIGCONT))
        time.sleep(1.2)
        b.take_steps("sim_stop")

        # 4. fuzzing the servo's inputs (tracking meanwhile: the stream goes on)
        before = b.health.wait_for(lambda m: True, 10).counters
        expected, sent = dict.fromkeys(FUZZ_KEYS, 0), 0
        others = [example(ServiceHealth), example(ServoStatus)]
        for k, mtype in FUZZ_KEYS.items():
            base = example(BY_NAME[mtype])
            if mtype == "ServoCommand":
                base = msgspec.structs.replace(base, action="stop")
            if mtype == "HandCommand":
                base = msgspec.structs.replace(base, action="open")
            for payload, enc, _kind in payloads(base, others, args.fuzz_n, seed=zlib.crc32(k.encode())):
                expected[k] += must_fail(payload, type(base), enc)
                bus.put_raw(k, payload, enc)
                sent += 1

        def counted(m: ServiceHealth) -> bool:
            return all(m.counters.get(f"decode_errors:{k}", 0) - before.get(f"decode_errors:{k}", 0) >= expected[k]
                       for k in FUZZ_KEYS)
        try:
            after = b.health.wait_for(counted, 120).counters
        except TimeoutError:
            after = b.health.messages[-1].counters
        uncounted = sum(max(0, expected[k] - (after.get(f"decode_errors:{k}", 0) - before.get(f"decode_errors:{k}", 0)))
                        for k in FUZZ_KEYS)
        b.take_steps("fuzz")
        crashes = sum(p.proc.poll() is not None for p in procs)
        jump = max(*b.steps.values(), part_jump, r_jump)
        print(f"e-stop from this process (normal priority): received p50 {np.median(received):.1f} max "
              f"{max(received):.1f} ms; at the servo's stamp p50 {np.median(at_servo):.1f} max {max(at_servo):.1f} ms")
        print(f"e-stop from the button process (real-time: {not args.no_rt_button}): at the servo's stamp p50 "
              f"{np.median(from_button):.1f} max {max(from_button):.1f} ms (busy loops: {args.busy})")
        print(f"hold_ms (last reference held) upstream: {[round(x, 1) for x in b.holds[:2]]}; "
              f"halt_ms upstream: {[round(x) for x in halts]}; recover_s: {[round(x, 2) for x in recovers]}; "
              f"sim SIGSTOP halt {sim_halt:.0f} ms, recover {sim_recover:.2f} s; halt reasons {b.reasons}")
        print("largest per-tick command step by phase, rad: " + ", ".join(f"{k} {v:.4f}" for k, v in b.steps.items()))
        print(f"fuzz: {sent} payloads, {sum(expected.values())} refused by the codec, {uncounted} uncounted; "
              f"servo estop_overrides={after.get('estop_overrides', 0)}")
        print(f"partition (two namespace hosts): halt_ms from the arrival of the last reference across the link "
              f"{[round(x) for x in part_halts]} ({len(part_halts)} of {args.partitions} trials halted on the stale reference); recover_s {[round(x, 2) for x in part_recovers]}; largest step "
              f"over partitions and the lossy link ({lossy}) {part_jump:.4f} rad")
        print(f"router SIGKILL + restart (client stack): halt_ms {[round(x) for x in r_halts]}; rejoined s "
              f"{[round(x, 2) for x in r_rejoins]}; resume -> tracking s {[round(x, 2) for x in r_resumes]}; "
              f"largest step after {r_jump:.4f} rad")
        print(f"trust probe: unauthorized pairs received {unauthorized}, {trust_summary}")
        part = f"{p99(part_halts):.0f}" if part_halts else "na"
        part_rec = f"{p99(part_recovers):.2f}" if part_recovers else "na"
        print(f"BENCH faults kills={b.kills} estop_lost={lost} estop_ms_p99_loaded={p99(received):.1f} "
              f"estop_servo_ms_p99_loaded={p99(at_servo):.1f} estop_button_ms_p99_loaded={p99(from_button):.1f} hold_ms_p99={p99(b.holds[:2]):.0f} halt_ms_p99={p99(halts):.0f} "
              f"recover_s_p99={p99(recovers):.2f} sim_halt_ms={sim_halt:.0f} cmd_jump_rad_max={jump:.4f} "
              f"cmd_step_tracking_rad={b.steps['tracking']:.4f} "
              f"partition_halt_ms={part} partition_recover_s={part_rec} router_halt_ms={p99(r_halts):.0f} "
              f"router_rejoin_s={p99(r_rejoins):.2f} router_resume_s={p99(r_resumes):.2f} fuzz_msgs={sent} fuzz_uncounted={uncounted} "
              f"crashes={crashes} unauthorized_accepted={unauthorized}")
        return 0
    finally:
        for p in busy:
            p.kill()
        if upstream is not None:
            upstream.stop()
        if button is not None:
            button.close()
        for p in procs:
            p.stop()
        bus.close()


if __name__ == "__main__":
    sys.exit(main())
