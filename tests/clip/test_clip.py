"""Offline tool: `kagami retarget CLIP.bvh --robot R --out motion.npz` on a real mocap clip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kagami.clip.cli import main
from kagami.robot import load_profile
from support.harness import shared_data


@pytest.fixture
def clip_path():
    return shared_data("mocap", "bandai_namco", "dataset-2_raise-up-right-hand_normal_001.bvh")


def test_retarget_clip_writes_motion_and_prints_bench_line(clip_path, tmp_path, capsys):
    out = tmp_path / "motion.npz"
    assert main([str(clip_path), "--robot", "talos", "--out", str(out), "--rate", "100",
                 "--distance-every", "10"]) == 0
    text = capsys.readouterr().out
    last = text.strip().splitlines()[-1]
    assert last.startswith("BENCH retarget-clip hand_err_mm_p50=")
    fields = dict(kv.split("=") for kv in last.split()[2:])
    assert set(fields) == {"hand_err_mm_p50", "hand_err_mm_p95", "limit_violations", "min_self_dist_mm", "frames_per_s"}
    assert int(fields["limit_violations"]) == 0
    profile = load_profile("talos")
    assert float(fields["min_self_dist_mm"]) >= profile.collision.safety_margin * 1e3 - 1e-3
    data = np.load(out)
    assert list(data["names"]) == list(profile.reference_joints)
    T = len(data["times"])
    assert data["q"].shape == (T, len(profile.reference_joints)) and T > 100
    assert np.all(np.isfinite(data["q"]))
    metrics = json.loads(str(data["metrics"]))
    assert metrics["limit_violations"] == 0
    # the robot's right hand really goes up with the operator's
    rw = list(data["descriptor_names"]).index("right_wrist")
    assert data["positions"][:, rw, 2].max() - data["positions"][0, rw, 2] > 0.2
    # and follows its scaled target closely most of the time
    err = np.linalg.norm(data["positions"][:, rw] - data["targets"][:, rw], axis=1)
    assert np.percentile(err, 25) < 0.005 and np.median(err) < 0.05  # lags only in the fast raise


def test_g1_profile_retargets_a_clip_too(clip_path, capsys):
    assert main([str(clip_path), "--robot", "g1", "--rate", "50", "--distance-every", "10"]) == 0
    fields = dict(kv.split("=") for kv in capsys.readouterr().out.strip().splitlines()[-1].split()[2:])
    assert int(fields["limit_violations"]) == 0


def test_cli_errors(tmp_path, capsys):
    assert main([str(tmp_path / "missing.bvh")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nnonsense")
    assert main([str(bad)]) == 1
    assert "cannot read" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0


def test_guard_slides_along_a_constraint_instead_of_freezing():
    """After a real clip pressed a shoulder against the torso hull, the hand must still reach its
    (reachable) final target: the guard removes only the approaching part of each step."""
    from kagami.clip.track import task_frames
    from kagami.perception.bvh import descriptor_track, load_bvh
    from kagami.retarget.cclik import Target
    from kagami.retarget.collision import all_distances
    from kagami.retarget.retargeter import Retargeter
    from kagami.robot import build_model

    path = shared_data("mocap", "bandai_namco", "dataset-2_wave-right-hand_normal_001.bvh")
    track = descriptor_track(load_bvh(path), 200.0, anchor="follow")
    robot = build_model(load_profile("talos"))
    rt = Retargeter(robot)
    frames = task_frames(track.names, track.points, 200.0)
    for f in frames:
        rt.process(f)
    final = {k: Target(v.position, np.zeros(3)) for k, v in rt.targets(frames[-1]).items()}
    for _ in range(300):
        r = rt.solver.step(final, 0.005)
    assert r.errors["right_wrist"] < 0.01
    assert all_distances(robot, rt.solver.q).min() >= robot.profile.collision.safety_margin - 1e-6
