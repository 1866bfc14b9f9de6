"""Console logic without a browser: rates, services board, command history, mode badge, series,
latency, action builders, the state store and the HTML it renders."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kagami.console import actions, render
from kagami.console.badge import badge
from kagami.console.health_board import HEALTH_STALE_S, HealthBoard, error_counters
from kagami.console.history import CommandHistory, source_label, validate_text
from kagami.console.latency import origin_latency_ms
from kagami.console.rates import HIGH_FACTOR, LOW_FRACTION, check, classify, expected_for, expected_hz
from kagami.console.series import RollingSeries
from kagami.console.state import ConsoleState
from kagami.protocol import (TOPICS, HandCommandSpec, Header, JointState, LoopStats, NudgeSpec, RejectionSpec,
                             ServiceHealth, ServoStatus, SpeechCommand, Trace)


def hdr(source: str = "t", seq: int = 0, stamp: int = 1_000, origin: Trace | None = None) -> Header:
    return Header(source=source, seq=seq, stamp_ns=stamp, wall_ns=stamp, origin=origin)


# ---------------------------------------------------------------- rates
def test_expected_rates_come_from_the_topics_table() -> None:
    assert expected_hz("~14 Hz") == 14.0
    assert expected_hz("200 Hz (one per frame)") == 200.0
    assert expected_hz("10 Hz and on every mode change") == 10.0
    assert expected_hz("on demand") is None and expected_hz("per utterance") is None
    for topic in TOPICS:
        assert expected_for(topic.suffix) == expected_hz(topic.rate)
    assert expected_for("health/servo") == 1.0
    assert expected_for("no/such/key") is None


def test_rate_classes_at_their_boundaries() -> None:
    assert classify(200.0, 200.0) == "ok"
    assert classify(LOW_FRACTION * 200.0, 200.0) == "ok"
    assert classify(LOW_FRACTION * 200.0 - 0.1, 200.0) == "low"
    assert classify(HIGH_FACTOR * 200.0 + 0.1, 200.0) == "high"
    assert classify(0.0, 200.0) == "silent"
    assert classify(3.0, None) == "on-demand"
    assert check("robot/state", 50.0).status == "low"


# ---------------------------------------------------------------- services board
def health(service: str, **kw) -> ServiceHealth:
    return ServiceHealth(header=hdr(service), service=service, state=kw.pop("state", "ok"), uptime_s=5.0, **kw)


def test_board_lists_stack_services_and_marks_down_stale_and_errors() -> None:
    b = HealthBoard()
    rows = {r.service: r for r in b.rows(0.0)}
    assert set(rows) >= {"servo", "speech", "console"} and all(r.state == "down" for r in rows.values())
    b.set_alive("servo", True)
    assert b.row("servo", 0.0).state == "no health"
    b.on_health(health("servo", rates_out={"robot/command": 120.0}, counters={"decode_errors": 2,
                                                                             "decode_errors:robot/state": 2,
                                                                             "deadline_misses": 3, "ticks": 9}), 10.0)
    r = b.row("servo", 10.5)
    assert r.state == "ok" and r.errors == 5
    assert dict(r.error_detail) == {"decode_errors": 2, "deadline_misses": 3}
    assert r.rates_out[0].status == "low" and r.rates_out[0].expected_hz == 200.0
    assert b.row("servo", 10.0 + HEALTH_STALE_S + 0.1).state == "stale"
    b.set_alive("servo", False)
    assert b.row("servo", 10.5).state == "down" and b.gone("servo")
    assert not b.gone("speech")  # never seen alive: not "gone"
    b.set_alive("test-abc", True)
    b.set_alive("mytool", True)
    assert "mytool" in b.services() and "test-abc" not in b.services()


def test_error_counters_skip_per_key_breakdowns() -> None:
    assert error_counters({"decode_errors": 1, "decode_errors:x": 1, "ticks": 4, "rejected": 2,
                           "out_of_order": 3}) == {"decode_errors": 1, "out_of_order": 3}


# ---------------------------------------------------------------- history
def test_history_matches_replies_by_origin_then_text_and_expires() -> None:
    h = CommandHistory(reply_timeout_s=3.0)
    u1, u2 = hdr("console", 1), hdr("console", 2)
    a = h.add("open  left hand", 0.0, u1.trace())
    b = h.add("open left hand", 0.5, u2.trace())
    assert a.text == "open left hand"
    # the reply to the second utterance (by origin) must not land on the first
    r = h.on_reply(SpeechCommand(header=hdr("speech", 0, origin=u2.trace()), text="open left hand",
                                 command=HandCommandSpec(side="left", action="open"), describe="open the left hand"), 1.0)
    assert r.id == b.id and r.status == "parsed" and r.kind == "hand" and r.describe == "open the left hand"
    assert h.entries[0].status == "sent"
    # a reply without origin matches the oldest pending entry with the same text
    r = h.on_reply(SpeechCommand(header=hdr("speech", 1), text="open left hand",
                                 command=HandCommandSpec(side="left", action="open")), 1.1)
    assert r.id == a.id and r.describe == "hand"
    h.add("fly", 2.0)
    h.expire(5.1)
    assert h.entries[-1].status == "no reply"
    late = h.on_reply(SpeechCommand(header=hdr("speech", 2), text="fly",
                                    command=RejectionSpec(reason="not in the grammar", suggestions=["stop"])), 6.0)
    assert late.status == "rejected" and late.reason == "not in the grammar" and late.suggestions == ("stop",)
    ext = h.on_reply(SpeechCommand(header=hdr("speech", 3), text="move right hand up",
                                   command=NudgeSpec(descriptor="right_wrist", displacement=[0, 0, 0.02]),
                                   describe="right wrist up 2 cm"), 7.0)
    assert ext.external and ext.status == "parsed" and h.newest_first()[0] == ext


def test_spoken_commands_join_the_typed_history_marked_as_spoken() -> None:
    h = CommandHistory()
    typed = h.add("open left hand", 0.0, hdr("console", 1).trace())
    # a spoken command of the same text is its own entry, never the pending typed one's reply
    spoken = h.on_reply(SpeechCommand(header=hdr("speech", 0, origin=hdr("mic", 7).trace()), text="open left hand",
                                      command=HandCommandSpec(side="left", action="open"), describe="open the left hand",
                                      spoken=True, confidence=0.874), 0.5)
    assert spoken.id != typed.id and h.entries[0].status == "sent"
    assert spoken.spoken and spoken.confidence == pytest.approx(0.874) and spoken.status == "parsed"
    assert source_label(spoken) == "spoken, confidence 0.87"
    assert source_label(h.entries[0]) == ""
    unheard = h.on_reply(SpeechCommand(header=hdr("speech", 1), text="", spoken=True, confidence=0.0,
                                       command=RejectionSpec(reason="did not catch that: clipped", suggestions=["stop"])),
                         1.0)
    assert unheard.text == "(nothing recognized)" and unheard.status == "rejected"
    other = h.on_reply(SpeechCommand(header=hdr("speech", 2), text="stop", command=RejectionSpec(reason="x")), 1.1)
    assert source_label(other) == "other tool"
    html = render.history_html(h.newest_first())
    assert html.count('data-source="spoken"') == 2 and html.count('data-source="typed"') == 1
    assert "spoken, confidence 0.87" in html and "spoken, confidence 0.00" in html
    assert 'data-source="external"' in html and "(other tool)" in html


def test_history_is_bounded_and_text_validated() -> None:
    h = CommandHistory(limit=5)
    for i in range(12):
        h.add(f"cmd {i}", float(i))
    assert [e.text for e in h.entries] == [f"cmd {i}" for i in range(7, 12)]
    with pytest.raises(ValueError, match="box was empty"):
        validate_text("   ")
    with pytest.raises(ValueError, match="too long"):
        validate_text("x" * 501)
    assert validate_text("  stop \n now ") == "stop now"


# ---------------------------------------------------------------- badge
def servo_status(mode: str = "tracking", contact: bool = False, seq: int = 0) -> ServoStatus:
    return ServoStatus(header=hdr("servo", seq), mode=mode, contact=contact, residual=0.0, threshold=1.0)


def test_badge_shows_reported_mode_and_never_a_stale_one() -> None:
    b = badge(servo_status("floating", contact=True), 10.0, 10.2)
    assert (b.mode, b.label, b.contact) == ("floating", "FLOATING", True)
    assert badge(servo_status("tracking"), 10.0, 11.5, stale_s=1.0).mode == "unknown"
    assert "silent" in badge(servo_status(), 10.0, 11.5).detail
    assert badge(None, None, 0.0).mode == "unknown" and badge(None, None, 0.0).contact is None
    assert badge(servo_status(), 10.0, 10.1, servo_alive=False).mode == "unknown"
    pending = badge(servo_status("tracking"), 10.0, 10.1, estop_sent_at=10.05)
    assert pending.estop_unconfirmed and pending.mode == "tracking" and "not yet confirmed" in pending.detail
    assert not badge(servo_status("estop"), 10.0, 10.1, estop_sent_at=9.9).estop_unconfirmed


# ---------------------------------------------------------------- series and latency
def test_rolling_series_window_order_and_shape() -> None:
    s = RollingSeries(("a", "b"), window_s=10.0)
    for t in range(30):
        s.add(float(t), t, -t)
    s.add(5.0, 99, 99)  # out of order: ignored
    t, a, b = s.arrays(now=29.0)
    assert t[0] == -10.0 and t[-1] == 0.0 and len(t) == 11
    np.testing.assert_array_equal(a, -b)
    with pytest.raises(ValueError):
        s.add(31.0, 1.0)


def test_latency_from_origin_monotonic_or_wall() -> None:
    origin = Trace(source="perception", seq=3, stamp_ns=1_000_000, wall_ns=5_000_000)
    h = hdr("retarget", 9, stamp=2_000_000, origin=origin)
    assert origin_latency_ms(h, 11_000_000, 0) == pytest.approx(10.0)
    # origin from another host (monotonic ahead of ours): wall clocks
    assert origin_latency_ms(h, 500_000, 12_000_000) == pytest.approx(7.0)
    assert origin_latency_ms(hdr(), 10**9, 10**9) is None


# ---------------------------------------------------------------- actions
def test_push_force_has_the_asked_magnitude_and_mirrors_outward() -> None:
    w = actions.push(hdr(), actions.PushSpec("arm_right_7_link", "outward", 40.0, 0.5))
    assert w.force == [0.0, -40.0, 0.0] and w.duration_s == 0.5 and w.body == "arm_right_7_link"
    w = actions.push(hdr(), actions.PushSpec("arm_left_7_link", "outward", 40.0, 0.5))
    assert w.force == [0.0, 40.0, 0.0]
    for d in actions.PUSH_DIRECTIONS:
        assert math.isclose(np.linalg.norm(actions.push_force(d, 25.0, False)), 25.0)
    with pytest.raises(ValueError):
        actions.push_force("sideways", 10.0, False)
    with pytest.raises(ValueError):
        actions.push_force("up", 0.0, False)
    with pytest.raises(ValueError, match="clip"):
        actions.source_control(hdr(), "start", "bvh", " ")
    assert actions.source_control(hdr(), "stop", "bvh").action == "stop"
    assert actions.servo_command(hdr(), "estop").action == "estop"


# ---------------------------------------------------------------- state store
def js(seq: int, source: str = "sim") -> JointState:
    return JointState(header=hdr(source, seq), names=["a"], q=[float(seq)], qd=[0.0], tau=[0.0])


def test_state_drops_out_of_order_and_counts_it() -> None:
    s = ConsoleState()
    s.on_state(js(5), now=1.0)
    s.on_state(js(4), now=1.1)
    s.on_state(js(5), now=1.2)
    assert s.snapshot(2.0).state.msg.q == [5.0]  # type: ignore[union-attr]
    assert s.counter_values()["out_of_order"] == 2
    s.on_state(js(0, source="sim2"), now=1.3)  # another source has its own sequence
    assert s.snapshot(2.0).state.msg.header.source == "sim2"  # type: ignore[union-attr]
    s.on_state(js(6000), now=1.4)
    s.on_state(js(1), now=1.5)  # far behind: the source restarted, accept it
    assert s.snapshot(2.0).state.msg.q == [1.0]  # type: ignore[union-attr]


def test_state_estop_pending_until_servo_reports_it() -> None:
    s = ConsoleState()
    s.sent_servo("estop", now=1.0)
    assert s.snapshot(1.1).estop_sent_at == 1.0
    s.on_servo(servo_status("tracking", seq=1), now=1.2)
    assert s.snapshot(1.3).estop_sent_at == 1.0
    s.on_servo(servo_status("estop", seq=2), now=1.4)
    assert s.snapshot(1.5).estop_sent_at is None
    s.sent_servo("estop", now=2.0)
    s.sent_servo("reset", now=2.1)
    assert s.snapshot(2.2).estop_sent_at is None


def test_state_plots_servo_jitter_and_tracking() -> None:
    s = ConsoleState()
    loop = LoopStats(rate_hz=200.0, ticks=10, missed=0, period_ms_p50=5.0, jitter_ms_p50=0.1, jitter_ms_p99=0.4,
                     compute_ms_p50=0.2, compute_ms_p99=0.3)
    s.on_servo(ServoStatus(header=hdr("servo", 0), mode="tracking", contact=False, residual=0.0, threshold=1.0,
                           loop=loop, tracking_error_max=0.02), now=1.0)
    t, p50, p99 = s.jitter.arrays(1.0)
    assert (p50[-1], p99[-1]) == (0.1, 0.4)
    assert s.tracking.latest() == (0.02,)


# ---------------------------------------------------------------- html
def test_html_is_escaped_and_tagged() -> None:
    h = CommandHistory()
    h.add("<script>x</script>", 0.0)
    html = render.history_html(h.newest_first())
    assert "<script>" not in html and "&lt;script&gt;" in html and 'data-status="sent"' in html
    b = render.badge_html(badge(servo_status("halted"), 0.0, 0.1))
    assert 'data-mode="halted"' in b and "HALTED" in b and 'data-contact="no contact"' in b
    board = HealthBoard()
    board.set_alive("servo", True)
    board.on_health(health("servo", rates_out={"robot/command": 199.0}), 0.0)
    table = render.services_html(board.rows(0.5))
    assert 'data-service="servo" data-state="ok"' in table and "199.0/200 Hz" in table
    assert 'data-service="speech" data-state="down"' in table
