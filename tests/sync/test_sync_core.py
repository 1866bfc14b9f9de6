"""Unit tests of the pure sync modules: ordering table, clock mapping, stream buffering and
staleness, nudge accumulation (p_d = p_r + Δp, paper Section V) and the synchronizer."""

from __future__ import annotations

import numpy as np
import pytest

from kagami.protocol import (BodyKeypoints, EStopSpec, Header, HeadPose, NudgeSpec, RejectionSpec, ResetSpec,
                             SpeechCommand, StopSpec)
from kagami.sync.clock import ClockMapper, same_host
from kagami.sync.core import Synchronizer, SyncSettings
from kagami.sync.nudges import NudgeAccumulator
from kagami.sync.ordering import LastSeen, classify
from kagami.sync.stream import Stream, StreamSettings

MS = 1_000_000
T0 = 1_000_000_000_000  # an arbitrary local monotonic time
W0 = 1_700_000_000_000_000_000  # its wall-clock counterpart (same host)


@pytest.mark.parametrize(("last", "msg", "verdict"), [
    (None, ("p", 0, 10), "first"),
    (("p", 5, 100), ("q", 6, 110), "restart"),
    (("p", 5, 100), ("p", 5, 100), "duplicate"),
    (("p", 5, 100), ("p", 6, 110), "new"),
    (("p", 5, 100), ("p", 4, 90), "out_of_order"),
    (("p", 5, 100), ("p", 5, 90), "out_of_order"),
    (("p", 5, 100), ("p", 0, 500), "restart"),
    (("p", 5, 100), ("p", 5, 200), "restart"),
    (("p", 5, 100), ("p", 7, 100), "out_of_order"),
    (("p", 5, 100), ("p", 7, 50), "out_of_order"),
])
def test_ordering_table(last, msg, verdict) -> None:
    assert classify(LastSeen(*last) if last else None, *msg) == verdict


def test_same_host_detection() -> None:
    assert same_host(T0, W0, T0 + 3 * MS, W0 + 3 * MS, MS)
    assert not same_host(T0 + 10_000 * MS, W0, T0 + 3 * MS, W0 + 3 * MS, MS)


def test_clock_modes() -> None:
    # same host: stamps are used as they are
    auto = ClockMapper("auto", MS)
    assert auto.to_local(T0, W0, T0 + 2 * MS, W0 + 2 * MS) == T0 and not auto.remote
    # another host whose monotonic clock is 1000 s behind: offset = min(arrival - stamp)
    remote = ClockMapper("auto", MS)
    base = T0 - 1000 * 10 ** 9
    lat = [5, 2, 9, 3]
    mapped = [remote.to_local(base + k * 70 * MS, W0 + 12345 + k * 70 * MS, T0 + k * 70 * MS + lat[k] * MS,
                              W0 + 7 * 10 ** 9 + k * 70 * MS) for k in range(4)]
    assert remote.remote
    assert remote.offset_ns == T0 - base + 2 * MS  # the fastest delivery seen
    assert mapped[3] == T0 + 3 * 70 * MS + 2 * MS
    assert all(m <= T0 + k * 70 * MS + lat[k] * MS for k, m in enumerate(mapped))  # never in the future
    assert ClockMapper("receive").to_local(5, 6, T0, W0) == T0
    # a source clock running ahead is clamped to the arrival time and counted
    src = ClockMapper("source", MS)
    assert src.to_local(T0 + 50 * MS, W0, T0, W0) == T0 and src.future_clamps == 1
    with pytest.raises(ValueError):
        ClockMapper("guess")  # type: ignore[arg-type]


def _stream(**kw) -> Stream:
    return Stream(StreamSettings("body", kw.pop("timeout", 500 * MS), 100 * MS, **kw))


def _offer(s: Stream, seq: int, t: int, recv: int | None = None, source: str = "p") -> str:
    recv = t + MS if recv is None else recv
    return s.offer(source, seq, t, W0 + (t - T0), recv, W0 + (recv - T0), ("x",), np.array([[float(seq), 0, 0]]),
                   np.ones(1))


def test_stream_drops_duplicates_and_out_of_order_and_counts_them() -> None:
    s = _stream()
    assert _offer(s, 0, T0) == "first"
    assert _offer(s, 1, T0 + 70 * MS) == "new"
    assert _offer(s, 1, T0 + 70 * MS) == "duplicate"
    assert _offer(s, 0, T0) == "out_of_order"
    assert _offer(s, 2, T0 + 140 * MS) == "new"
    assert [x.t_ns for x in s.buffer] == [T0, T0 + 70 * MS, T0 + 140 * MS]
    c = s.counters()
    assert c["body_duplicate"] == 1 and c["body_out_of_order"] == 1 and c["body_accepted"] == 3


def test_stream_restart_and_resume_after_silence_clear_the_buffer() -> None:
    s = _stream()
    for k in range(3):
        _offer(s, k, T0 + k * 70 * MS)
    assert _offer(s, 0, T0 + 300 * MS) == "restart"  # counter reset, clock went on
    assert len(s.buffer) == 1
    assert _offer(s, 1, T0 + 2000 * MS) == "new"  # after 1.7 s of silence: a fresh start
    assert len(s.buffer) == 1 and s.counts["resumed"] == 1


def test_stream_validity_and_late_samples() -> None:
    s = _stream(timeout=500 * MS)
    assert not s.valid(T0) and s.at(T0, T0) is None
    _offer(s, 0, T0)
    assert s.valid(T0 + 500 * MS) and not s.valid(T0 + 501 * MS)
    assert s.at(T0, T0 + 600 * MS) is None  # silent: retarget must hold
    assert _offer(s, 1, T0 + 10 * MS, recv=T0 + 900 * MS) == "late"  # arrived already stale


def test_nudges_accumulate_clamp_ramp_and_clear() -> None:
    acc = NudgeAccumulator(ramp_ns=100 * MS, max_offset_m=0.05)
    acc.add("right_wrist", np.array([0.0, 0.0, 0.02]), T0)
    assert acc.selected == "right_wrist"
    (d, o), = acc.offsets(T0 + 50 * MS)
    assert d == "right_wrist" and o == pytest.approx([0, 0, 0.01])  # halfway through the ramp
    assert acc.offsets(T0 + 100 * MS)[0][1] == pytest.approx([0, 0, 0.02])
    acc.add("right_wrist", np.array([0.0, 0.0, 0.02]), T0 + 200 * MS)
    assert acc.offsets(T0 + 300 * MS)[0][1] == pytest.approx([0, 0, 0.04])  # Δp accumulates
    acc.add("right_wrist", np.array([0.0, 0.0, 0.02]), T0 + 400 * MS)
    assert acc.offsets(T0 + 500 * MS)[0][1] == pytest.approx([0, 0, 0.05]) and acc.clamped == 1
    acc.add("left_wrist", np.array([0.01, 0.0, 0.0]), T0 + 500 * MS)
    assert acc.selected == "left_wrist" and len(acc.offsets(T0 + 600 * MS)) == 2
    acc.clear(T0 + 700 * MS)
    assert acc.selected is None
    assert acc.offsets(T0 + 750 * MS)[0][1] == pytest.approx([0, 0, 0.025])  # ramping back
    assert acc.offsets(T0 + 800 * MS) == []


def _kp(seq: int, t: int, points, names=("right_wrist",), source: str = "perception") -> BodyKeypoints:
    return BodyKeypoints(header=Header(source=source, seq=seq, stamp_ns=t, wall_ns=W0 + (t - T0)), names=list(names),
                         points=points, confidence=[0.9] * len(names))


def _speech(seq: int, spec) -> SpeechCommand:
    return SpeechCommand(header=Header(source="speech", seq=seq, stamp_ns=T0, wall_ns=W0), text="x", command=spec)


def test_synchronizer_frame_fields_and_origin() -> None:
    sync = Synchronizer(SyncSettings(delay_s=0.1, nudge_ramp_s=0))
    for k in range(6):
        t = T0 + k * 70 * MS
        sync.on_keypoints(_kp(k, t, [[0.1 * k, 0, 1.0]]), t + MS, W0 + (t - T0) + MS)
    now = T0 + 5 * 70 * MS + 20 * MS
    f = sync.build(now)
    msg = f.message(Header(source="sync", seq=0, stamp_ns=now, wall_ns=W0, origin=f.origin))
    assert msg.body_valid and not msg.head_valid and not msg.extrapolated
    assert msg.target_ns == now - 100 * MS
    (d,) = msg.descriptors
    x = 0.1 * (msg.target_ns - T0) / (70 * MS)
    assert d.name == "right_wrist" and d.position == pytest.approx([x, 0, 1.0])
    assert d.velocity == pytest.approx([0.1 / 0.07, 0, 0]) and d.confidence == pytest.approx(0.9)
    assert msg.header.origin is not None and msg.header.origin.seq == 5  # newest keypoints used
    assert msg.header.origin.source == "perception"


def test_synchronizer_nudges_from_speech() -> None:
    sync = Synchronizer(SyncSettings(nudge_ramp_s=0))
    nudge = NudgeSpec(descriptor="right_wrist", displacement=[0.0, 0.0, 0.03])
    assert sync.on_speech(_speech(0, nudge), T0) == "nudge"
    assert sync.on_speech(_speech(0, nudge), T0) == "duplicate"
    assert sync.on_speech(_speech(1, nudge), T0) == "nudge"
    assert sync.on_speech(_speech(2, NudgeSpec(descriptor="head", displacement=[0.0, 0.0, 1.0])), T0) == \
        "unknown_descriptor"
    assert sync.on_speech(_speech(3, RejectionSpec(reason="no")), T0) == "ignored"
    built = sync.build(T0 + MS)
    f = built.message(Header(source="s", seq=0, stamp_ns=1, wall_ns=1))
    assert f.selected == "right_wrist" and f.nudges[0].offset == pytest.approx([0, 0, 0.06])
    assert not f.body_valid and built.origin is None
    for seq, spec in ((4, StopSpec()), (6, ResetSpec()), (8, EStopSpec())):
        sync.on_speech(_speech(seq, nudge), T0)
        assert sync.on_speech(_speech(seq + 1, spec), T0 + 2 * MS) == "cleared"
        f = sync.build(T0 + 3 * MS).message(Header(source="s", seq=0, stamp_ns=1, wall_ns=1))
        assert f.nudges == [] and f.selected is None


def test_untracked_head_invalidates_the_head_part() -> None:
    sync = Synchronizer(SyncSettings(delay_s=0))

    def head(seq, t, tracked=True):
        return HeadPose(header=Header(source="face", seq=seq, stamp_ns=t, wall_ns=W0 + (t - T0)), pan=0.1 * seq,
                        tilt=0.0, tracked=tracked)
    sync.on_head(head(0, T0), T0, W0)
    sync.on_head(head(1, T0 + 50 * MS), T0 + 50 * MS, W0 + 50 * MS)
    f = sync.build(T0 + 50 * MS).message(Header(source="s", seq=0, stamp_ns=1, wall_ns=1))
    assert f.head_valid and f.head_pan == pytest.approx(0.1) and f.head_pan_rate == pytest.approx(2.0)
    assert sync.on_head(head(2, T0 + 100 * MS, tracked=False), T0 + 100 * MS, W0 + 100 * MS) == "untracked"
    assert not sync.build(T0 + 100 * MS).message(Header(source="s", seq=0, stamp_ns=1, wall_ns=1)).head_valid


def test_descriptor_missing_from_newest_keypoints_is_omitted() -> None:
    sync = Synchronizer(SyncSettings(delay_s=0))
    sync.on_keypoints(_kp(0, T0, [[0, 0, 0], [1, 1, 1]], names=("right_wrist", "left_wrist")), T0, W0)
    sync.on_keypoints(_kp(1, T0 + 70 * MS, [[0, 0, 0]]), T0 + 70 * MS, W0 + 70 * MS)
    f = sync.build(T0 + 35 * MS).message(Header(source="s", seq=0, stamp_ns=1, wall_ns=1))
    assert [d.name for d in f.descriptors] == ["right_wrist"]
