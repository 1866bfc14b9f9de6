"""A network partition and a lossy, slow link between two hosts (issue 18), the hosts built from
network namespaces inside the test (``support.netns``; needs root or CAP_NET_ADMIN, iproute2 and
nftables — skipped, saying why, without them). Host ``a`` runs perception (synthetic gestures) and
sync, host ``b`` the router, retarget, servo and sim; the test observes from its own namespace over
a link that is never faulted.

* Partition (every packet on the a–b link dropped, longer than the 2 s lease): retarget's task
  frames stop, so do its references, and the servo halts on the stale reference; once healed the
  references flow again (the sessions of host ``a`` re-established) and the operator's resume makes
  it track.
* Lossy, slow link (5 % loss each way plus netem delay, or a rate limit where the kernel lacks
  netem): whatever the servo does — track, hold or halt — no per-tick command step exceeds its
  bound; after the link is healed it tracks again.

Timing is asserted only as a loose bound (CI is slow and busy); ``bench/faults.py`` measures
``partition_halt_ms``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from kagami.protocol import JointCommand, JointReference, ServoCommand, ServoStatus
from support.commands import max_step, servo_step_bound
from support.netns import unavailable
from support.operator import back_to_tracking, steady_tracking
from support.split_stack import SplitStack

SERVO = ("--state-timeout-s", "1.0", "--ref-timeout-s", "0.5")
"""As the other fault tests: a loaded CI machine starves sync and retarget for longer than 100 ms."""
HALT_BOUND_S = 5.0
"""Loose bound on the halt after a partition (the servo's reference timeout is 0.5 s here)."""


@pytest.fixture
def split() -> Iterator[SplitStack]:
    reason = unavailable()
    if reason:
        pytest.skip(f"no network namespaces here: {reason}")
    with SplitStack() as s:
        yield s


def test_partition_halts_then_recovers_and_a_lossy_link_never_jumps(split: SplitStack, talos) -> None:
    # started together, then awaited (their start-ups overlap: the test's own part is ~20 s)
    servo = split.start("servo", "b", SERVO, wait=0)
    for name, host, args in (("sim", "b", ()), ("retarget", "b", ("--profile", "talos")), ("sync", "a", ()),
                             ("perception", "a", ())):
        split.start(name, host, args, wait=0)
    for p in split.procs:
        p.wait_alive(120)
    bus = split.bus
    assert bus is not None
    status = bus.collect("servo/status", ServoStatus)
    commands = bus.collect("robot/command", JointCommand)
    refs = bus.collect("retarget/reference", JointReference)
    pub = bus.publisher("servo/command", ServoCommand)
    assert pub.wait_matched(30)

    def resume() -> None:
        pub.put(ServoCommand(header=pub.header(), action="resume", reason="partition test"))

    back_to_tracking(status, resume, 120)
    bound = servo_step_bound(talos)

    # 1. partition: halted on the stale reference, in time; then healed, resumed, tracking
    steady_tracking(status, resume)  # the halt below is the partition's, not a hiccup's before it
    status.clear()
    commands.clear()
    t0 = time.monotonic_ns()
    split.hosts.partition()
    halt = status.wait_for(lambda m: m.mode != "tracking", 30)
    # halted on the stale reference — or already floating (a false contact on a loaded machine:
    # gravity compensation, no reference tracked), as in test_upstream_faults
    assert halt.mode == "floating" or (halt.mode, halt.reason) == ("halted", "reference stale"), (halt.mode, halt.reason)
    assert (halt.header.stamp_ns - t0) / 1e9 < HALT_BOUND_S
    time.sleep(3.0)  # past the 2 s lease: host a's sessions are cut
    assert not any(m.mode == "tracking" for m in status.messages if m.header.stamp_ns > halt.header.stamp_ns)
    split.hosts.heal()
    refs.clear()
    refs.wait_for(lambda m: True, 60)  # frames cross the link again: references flow
    back_to_tracking(status, resume)
    time.sleep(1.5)  # the resume blend
    assert max_step(list(commands.messages)) <= bound

    # 2. a lossy, slow link: bounded steps whatever the servo does; then healed, tracking
    commands.clear()
    status.clear()
    what = split.hosts.degrade(5.0)
    time.sleep(4.0)
    split.hosts.heal()
    modes = sorted({(m.mode, m.reason) for m in status.messages})
    assert max_step(list(commands.messages)) <= bound, (what, modes)
    back_to_tracking(status, resume)
    time.sleep(1.5)
    assert max_step(list(commands.messages)) <= bound, (what, modes)
    assert servo.proc.poll() is None
    assert all(p.proc.poll() is None for p in split.procs), [p.service for p in split.procs if p.proc.poll() is not None]
