"""``kagami sim info | push | render``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from kagami.protocol import ContactReport
from kagami.sim.cli import main

pytestmark = pytest.mark.timeout(120)


def test_info_lists_the_units(capsys):
    assert main(["info", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    names = [j["name"] for j in out["joints"]]
    assert "arm_left_4_joint" in names and out["self_collision_pairs"] > 100
    assert out["hands"] == {"left": ["gripper_left_joint"], "right": ["gripper_right_joint"]}
    assert "kp" not in json.dumps(out)  # the gains stay hidden: the servo must identify them


def test_usage_errors(capsys):
    assert main([]) == 2
    assert main(["nope"]) == 2
    assert main(["info", "--profile", "no_such_robot"]) == 2
    assert "unknown robot" in capsys.readouterr().err
    assert main(["render", "--size", "big"]) == 2
    assert main(["render", "--view", "ceiling"]) == 2


def test_render_writes_rgb_and_depth(tmp_path):
    # a fresh interpreter: MUJOCO_GL must be set before MuJoCo is first imported
    code = ("import sys; from kagami.sim.cli import main; "
            f"sys.exit(main(['render', '--scene', '--size', '80x60', '--settle', '0.1', '--out', {str(tmp_path)!r}]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=90)
    if r.returncode == 1 and "cannot render offscreen" in r.stderr:
        pytest.skip(f"no headless OpenGL on this machine: {r.stderr.strip()[-200:]}")
    assert r.returncode == 0, r.stderr
    import cv2

    rgb = cv2.imread(str(tmp_path / "overview_rgb.png"))
    depth = np.load(tmp_path / "overview_depth.npy")
    assert rgb.shape == (60, 80, 3) and depth.shape == (60, 80)
    assert rgb.std() > 5  # not a blank image
    assert 0.5 < depth.min() < 5.0  # the robot and table are a couple of metres from the camera


def test_push_reaches_a_running_sim(bus, start_service):
    contacts = bus.collect("sim/contacts", ContactReport)
    start_service("sim", timeout=60)
    contacts.wait_count(1, timeout=30)
    args = ["push", "arm_left_7_link", "0", "0", "20", "--duration", "2", "--wait", "10",
            "--robot", bus.robot, "--connect", bus.endpoint, "--listen", "tcp/127.0.0.1:0"]
    assert main(args) == 0
    contacts.wait_for(lambda r: r.applied == ["arm_left_7_link"], timeout=15)
    assert main(["push", "arm_left_7_link", "0", "0", "1", "--duration", "99", "--wait", "5",
                 "--robot", bus.robot, "--connect", bus.endpoint, "--listen", "tcp/127.0.0.1:0"]) == 2


def test_png_writer_round_trips(tmp_path):
    import cv2

    from kagami.sim.camera import write_png

    img = np.random.default_rng(0).integers(0, 256, (7, 11, 3), dtype=np.uint8)
    write_png(tmp_path / "x.png", img)
    back = cv2.imread(str(tmp_path / "x.png"))[:, :, ::-1]
    np.testing.assert_array_equal(back, img)
    with pytest.raises(ValueError):
        write_png(tmp_path / "y.png", img.astype(float))
