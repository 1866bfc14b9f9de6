"""The servo's latch record (services/servo/kagami/servo/latch.py): atomic save and load, the mode a
restarted servo starts in, and how operator commands move the latch."""

from __future__ import annotations

import os

import pytest

from kagami.servo import latch, modes


def test_save_and_load_round_trip_leave_no_temporary_file(tmp_path):
    path = latch.state_file(tmp_path / "state", "talos", "servo")
    assert latch.load(path) is None
    rec = latch.LatchRecord("estop", True, "e-stop", 123)
    latch.save(path, rec)
    assert latch.load(path) == rec
    latch.save(path, latch.LatchRecord("none", False))
    assert latch.load(path) == latch.LatchRecord("none", False)
    assert os.listdir(path.parent) == [path.name]


def test_state_file_name_is_reduced_to_safe_characters(tmp_path):
    assert latch.state_file(tmp_path, "ta/los", "../x").name == "servo-ta_los-.._x.json"


@pytest.mark.parametrize("content", [b"", b"{", b"[]", b'{"version": 1, "latch": "maybe", "running": true}',
                                     b'{"version": 9, "latch": "none", "running": false}',
                                     b'{"version": 1, "latch": "none", "running": "yes"}', b"\xff\xfe"])
def test_an_unreadable_record_is_an_error_and_starts_halted(tmp_path, content):
    path = tmp_path / "servo-talos-servo.json"
    path.write_bytes(content)
    with pytest.raises(latch.LatchFileError):
        latch.load(path)
    state = latch.start_mode(None, auto_start=True, unreadable=True)
    assert state.mode == "halted" and not state.auto_start
    assert latch.start_latch(None, unreadable=True) == "stop"


def test_start_mode_of_each_record():
    first = latch.start_mode(None, auto_start=True)
    assert first.mode == "halted" and first.auto_start  # first clean start: auto-start as before
    clean = latch.start_mode(latch.LatchRecord("none", running=False), auto_start=True)
    assert clean.auto_start
    crashed = latch.start_mode(latch.LatchRecord("none", running=True), auto_start=True)
    assert crashed.mode == "halted" and not crashed.auto_start and "crash" in crashed.reason
    for running in (True, False):
        e = latch.start_mode(latch.LatchRecord("estop", running), auto_start=True)
        assert e.mode == "estop" and not e.auto_start
        s = latch.start_mode(latch.LatchRecord("stop", running), auto_start=True)
        assert s.mode == "halted" and not s.auto_start and "resume" in s.reason
    assert latch.start_latch(latch.LatchRecord("none", running=True)) == "stop"
    assert latch.start_latch(latch.LatchRecord("none", running=False)) == "none"


def test_an_estop_restart_needs_reset_then_resume():
    inp = modes.ModeInputs(ref_fresh=True, contact=False, contact_clear=True)
    state = latch.start_mode(latch.LatchRecord("estop", True), auto_start=True)
    assert modes.step(state, inp, None, 1).mode == "estop"  # fresh references do not auto-start it
    assert modes.step(state, inp, "resume", 1).mode == "estop"
    halted = modes.step(state, inp, "reset", 1)
    assert halted.mode == "halted" and modes.step(halted, inp, None, 2).mode == "halted"
    assert modes.step(halted, inp, "resume", 2).mode == "tracking"


def test_a_stopped_restart_never_auto_starts():
    inp = modes.ModeInputs(ref_fresh=True, contact=False, contact_clear=True)
    state = latch.start_mode(latch.LatchRecord("stop", True), auto_start=True)
    for _ in range(3):
        state = modes.step(state, inp, None, 1)
    assert state.mode == "halted"
    assert modes.step(state, inp, "resume", 2).mode == "tracking"


def test_latch_after_each_command():
    la = latch.latch_after
    assert la("none", "tracking", "estop", "estop") == "estop"
    assert la("estop", "estop", "estop", "resume") == "estop"
    assert la("estop", "estop", "halted", "reset") == "stop"
    assert la("none", "tracking", "halted", "stop") == "stop"
    assert la("stop", "halted", "tracking", "resume") == "none"
    assert la("stop", "halted", "halted", "resume") == "stop"  # a refused resume keeps the latch
    assert la("none", "tracking", "halted", None) == "none"  # a stale reference is no operator latch
    assert la("none", "tracking", "floating", None) == "none"
