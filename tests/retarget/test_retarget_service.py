"""Contract test of the retarget service through Zenoh: frames in, references out, invalid -> hold."""

from __future__ import annotations

import time

import numpy as np

from kagami.protocol import DescriptorTarget, JointReference, RetargetStatus, ServiceHealth, TaskFrame
from kagami.robot import load_profile

HUMAN = {"left_shoulder": (0.0, 0.18, 1.45), "right_shoulder": (0.0, -0.18, 1.45),
         "left_elbow": (0.05, 0.22, 1.17), "right_elbow": (0.05, -0.22, 1.17),
         "left_wrist": (0.30, 0.22, 1.15), "right_wrist": (0.30, -0.22, 1.15)}


def frame(pub, k, *, body_valid=True, shift=0.0, target_ns=None):
    descs = [DescriptorTarget(name=n, position=[p[0] + shift, p[1], p[2]], velocity=[0.0, 0.0, 0.0])
             for n, p in HUMAN.items()]
    return TaskFrame(header=pub.header(), target_ns=target_ns if target_ns is not None else time.monotonic_ns(),
                     body_valid=body_valid, head_valid=True, head_pan=0.2, descriptors=descs)


def test_frames_in_references_out_invalid_holds(bus, start_service):
    refs = bus.collect("retarget/reference", JointReference)
    status = bus.collect("retarget/status", RetargetStatus)
    health = bus.collect("health/retarget", ServiceHealth)
    svc = start_service("retarget", "--profile", "talos", timeout=60)
    pub = bus.publisher("sync/frame", TaskFrame)
    assert pub.wait_matched(10)
    profile = load_profile("talos")

    # warm up until the routes both ways are established (early puts can be lost: platform fact)
    deadline = time.monotonic() + 30
    while not refs.messages and time.monotonic() < deadline:
        pub.put(frame(pub, 0))
        time.sleep(0.05)
    assert refs.messages, svc.output()
    time.sleep(0.2)
    refs.clear()

    sent = []
    for k in range(40):
        f = frame(pub, k)
        sent.append(f)
        pub.put(f)
        time.sleep(0.01)
    seqs = {f.header.seq for f in sent}

    def received() -> set[int]:
        return {m.header.origin.seq for m in list(refs.messages) if m.header.origin is not None}

    deadline = time.monotonic() + 30
    while max(received() | {-1}) < max(seqs) - 3 and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)
    origins = [m.header.origin.seq for m in list(refs.messages)
               if m.header.origin is not None and m.header.origin.seq >= min(seqs)]
    # one reference per frame (the transport may drop a few under load: congestion control DROP),
    # each carrying its frame's trace as origin, never twice
    assert set(origins) <= seqs and len(origins) == len(set(origins))
    # under overload the service supersedes (skips, and counts) frames it had no time for:
    # latency beats completeness; what is neither answered nor counted as superseded was lost
    # by the transport
    after = time.monotonic_ns()
    superseded = health.wait_for(lambda h: h.header.stamp_ns > after, timeout=15).counters.get("frames_superseded", 0)
    assert len(set(origins)) + superseded >= 0.8 * len(sent), (len(origins), superseded, svc.output()[-1500:])
    assert len(set(origins)) >= 0.5 * len(sent), (len(origins), superseded)
    assert all(m.header.origin.source == pub.node.service_id for m in refs.messages)
    last = max((m for m in refs.messages if m.header.origin is not None), key=lambda m: m.header.origin.seq)
    assert last.names == list(profile.reference_joints)
    assert len(last.q) == len(last.qd) == len(last.qdd) == len(profile.reference_joints)
    moving = np.abs(np.array(last.qd)).max()
    assert moving > 0.0

    def answer(make, timeout=20.0) -> JointReference:
        """Publish fresh frames from ``make()`` until one is answered (puts may drop under load)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            f = make()
            pub.put(f)
            try:
                return refs.wait_for(lambda m, s=f.header.seq: m.header.origin is not None and m.header.origin.seq == s, 0.5)
            except TimeoutError:
                continue
        raise TimeoutError("no reference answered the frames")

    # body invalid -> hold: same posture, zero velocity, still one reference per frame
    arm_idx = [i for i, n in enumerate(last.names) if n.startswith("arm_")]
    first_held = answer(lambda: frame(pub, 0, body_valid=False, shift=0.2))
    for _ in range(5):
        held = answer(lambda: frame(pub, 0, body_valid=False, shift=0.2))
        assert np.allclose(np.array(held.qd)[arm_idx], 0.0)
        assert np.allclose(np.array(held.q)[arm_idx], np.array(first_held.q)[arm_idx])
    q_hold = np.array(held.q)[arm_idx]

    # stale frame (stamped long ago) -> hold, everything still
    def stale_frame() -> TaskFrame:
        h = pub.header()
        return TaskFrame(header=type(h)(source=h.source, seq=h.seq, stamp_ns=1, wall_ns=1),
                         target_ns=time.monotonic_ns(), body_valid=True, head_valid=False,
                         descriptors=frame(pub, 0, shift=0.3).descriptors)
    stale = answer(stale_frame)
    assert np.allclose(stale.qd, 0.0) and np.allclose(np.array(stale.q)[arm_idx], q_hold)

    # malformed payload: counted, service survives and keeps answering
    bus.put_raw("sync/frame", b"\x00not a frame")
    answer(lambda: frame(pub, 0))

    st = status.wait_for(lambda m: m.nearest_distance is not None, 10)
    assert len(st.nearest_pair) == 2 and st.nearest_distance > profile.collision.safety_margin - 1e-6
    assert st.weight_names == list(profile.ik_joints) and len(st.weights) == len(profile.ik_joints)
    h = health.wait_for(lambda m: m.counters.get("held_stale", 0) >= 1 and m.counters.get("decode_errors", 0) >= 1, 10)
    assert h.counters["held_body_invalid"] >= 6
    assert svc.stop() == 0


def test_unknown_profile_exits_with_usage_error(bus, start_service):
    svc = start_service("retarget", "--profile", "nao", wait=False)
    code = svc.proc.wait(60)
    assert code == 2
    assert "known robots" in svc.output()
