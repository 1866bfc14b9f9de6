"""The simulated time-of-flight camera: pinhole conventions, real MuJoCo renders, the ToF noise
model's effects by their defining properties, and the ground truth's consistency with the image."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from kagami.perception import bvh, tofnoise
from kagami.perception.depthcam import DepthCamera
from kagami.perception.depthscene import CameraSpec, DepthScene, SceneSpec
from kagami.perception.depthsim import DepthSimulator, render_clip, render_synthetic
from kagami.perception.humanbody import (BODY_PLAN, SKELETON_POINTS, body_volumes, capsule, clip_skeleton,
                                         frame_z, mat_to_quat, synthetic_skeleton)
from kagami.perception.pinhole import CameraPose, Intrinsics
from support.harness import shared_data

HEAD = bvh.DESCRIPTORS.index("head")


def wall_depth(distance: float, camera: CameraSpec = CameraSpec()) -> np.ndarray:
    """The clean render of a bare wall square to the optical axis at ``distance``."""
    scene = DepthScene(camera, SceneSpec(wall_distance_m=distance, floor=False), plan=())
    with DepthCamera(scene) as cam:
        return cam.render()


@pytest.fixture(scope="module")
def sim() -> Iterator[DepthSimulator]:
    with DepthSimulator(noise="none") as s:
        yield s


@pytest.fixture(scope="module")
def idle_points() -> dict[str, np.ndarray]:
    return synthetic_skeleton("idle").at(0.0)


@pytest.fixture(scope="module")
def room_depth() -> np.ndarray:
    """The clean render of the room without the person (floor and wall)."""
    with DepthCamera(DepthScene(CameraSpec(), SceneSpec(), plan=())) as cam:
        return cam.render()


def body_mask(depth: np.ndarray, room: np.ndarray) -> np.ndarray:
    """Pixels at least 10 cm nearer than the empty room: the person."""
    return (depth > 0) & (depth < room - 0.1)


@pytest.fixture(scope="module")
def body_depth(sim: DepthSimulator, idle_points) -> np.ndarray:
    return sim.render_clean(idle_points)


# ---------------------------------------------------------------- pinhole


def test_intrinsics_of_a_70_degree_camera():
    k = Intrinsics.from_hfov(320, 240, 70.0)
    assert k.fx == pytest.approx(160 / math.tan(math.radians(35)))
    assert k.fx == k.fy and (k.cx, k.cy) == (159.5, 119.5)
    assert k.hfov_deg == pytest.approx(70.0)
    assert k.vfov_deg == pytest.approx(math.degrees(2 * math.atan(120 / k.fy)))
    p = np.array([[0.3, -0.2, 2.5], [-1.0, 0.4, 3.9]])
    uv = k.project(p)
    assert np.allclose(k.back_project(uv[:, 0], uv[:, 1], p[:, 2]), p)
    with pytest.raises(ValueError):
        Intrinsics(320, 240, -1.0, 1.0, 0.0, 0.0)


def test_camera_pose_faces_the_person():
    pose = CameraSpec().pose()  # 2.5 m in front, 1.2 m high, looking along -x
    assert np.allclose(pose.position, [2.5, 0.0, 1.2])
    assert np.allclose(pose.to_camera([0.0, 0.0, 1.2]), [0.0, 0.0, 2.5])  # straight ahead
    assert pose.to_camera([0.0, 0.5, 1.2])[0] > 0  # the person's left is on the image right
    assert pose.to_camera([0.0, 0.0, 2.0])[1] < 0  # up is up in the image (optical y points down)
    pts = np.random.default_rng(1).normal(size=(5, 3))
    assert np.allclose(pose.to_world(pose.to_camera(pts)), pts)
    pitched = CameraPose.looking_along_minus_x(np.array([2.5, 0.0, 1.2]), 20.0)
    assert np.allclose(pitched.rotation @ pitched.rotation.T, np.eye(3))
    assert pitched.to_camera([0.0, 0.0, 1.2])[1] < 0  # tilted down: the straight-ahead point moves up


# ---------------------------------------------------------------- render


@pytest.mark.parametrize("distance", [1.0, 3.7])
def test_a_wall_reads_its_distance_in_every_pixel_z_depth_not_ray_length(distance):
    depth = wall_depth(distance)
    k = CameraSpec().intrinsics()
    assert depth.shape == (240, 320) and depth.dtype == np.float32
    assert np.abs(depth - distance).max() < 2e-3, (depth.min(), depth.max())
    ray_at_corner = distance * math.hypot(1.0, math.hypot(k.cx / k.fx, k.cy / k.fy))
    assert ray_at_corner - distance > 0.2 * distance  # a ray-length image would differ clearly there


@pytest.mark.parametrize("camera", [CameraSpec(camera_pitch_deg=20.0),
                                    CameraSpec(image_width=160, image_height=120, hfov_deg=60.0,
                                               camera_height_m=0.8, camera_pitch_deg=-5.0)])
def test_a_tilted_camera_sees_the_floor_where_its_rays_meet_it(camera):
    scene = DepthScene(camera, SceneSpec(wall_distance_m=0.0), plan=())
    with DepthCamera(scene) as cam:
        depth = cam.render()
    k, pose = cam.intrinsics, cam.pose
    v, u = np.mgrid[0:k.height, 0:k.width]
    rays = pose.to_world(k.back_project(u, v, 1.0)) - pose.position  # z-depth 1 along each pixel's ray
    down = rays[..., 2] < -1e-3
    expected = np.where(down, camera.camera_height_m / np.where(down, -rays[..., 2], 1.0), 0.0)
    hit = down & (expected < 7.0)  # inside the 8 m floor, not at its rim
    assert hit.mean() > 0.2
    assert np.abs(depth[hit] - expected[hit]).max() < 0.005 * expected[hit].max()
    assert not depth[~down].any()  # above the horizon: nothing, no return


def test_nothing_in_view_is_no_return():
    scene = DepthScene(CameraSpec(), SceneSpec(wall_distance_m=0.0, floor=False), plan=())
    with DepthCamera(scene) as cam:
        assert not cam.render().any()


def test_the_room_and_the_body(body_depth, room_depth):
    d = body_depth
    assert (d > 0).all() and (room_depth > 0).all()  # floor and wall fill the view
    assert d[5, 5] == pytest.approx(4.0, abs=2e-3)  # top corner: the wall, 4 m away
    assert room_depth[-1, 5] < 2.5  # the bottom row sees the floor in front of the person
    body = body_mask(d, room_depth)
    rows, cols = np.nonzero(body)
    assert 0.03 < body.mean() < 0.15
    assert abs(cols.mean() - 159.5) < 25  # the person stands in the middle
    assert rows.min() > 5 and rows.max() < 239  # head to feet in view
    assert d[body].min() > 2.2  # the front of the body is ~2.4 m from the camera


def test_keypoints_lie_inside_the_body_behind_its_surface(sim, idle_points, body_depth):
    frame = sim.frame(idle_points, 0.0)
    assert np.allclose(frame.keypoints_cam, frame.pose.to_camera(frame.keypoints_world))
    for name, (u, v), p in zip(frame.names, frame.keypoints_px, frame.keypoints_cam):
        surface = body_depth[int(round(v)), int(round(u))]
        assert 0 < p[2] - surface < 0.25, (name, surface, p)  # the joint is just behind the visible surface


def _first_hit(direction: np.ndarray, solids: list[tuple[np.ndarray, np.ndarray, float]]) -> np.ndarray:
    """Where the ray from the origin along ``direction`` first enters one of the capsules
    ``(a, b, radius)`` (a sphere is a capsule with a == b), marched in 0.1 mm steps."""
    d = direction / np.linalg.norm(direction)
    ts = np.arange(1.0, 5.0, 1e-4)
    pts = ts[:, None] * d
    inside = np.zeros(ts.shape, dtype=bool)
    for a, b, radius in solids:
        ab = b - a
        w = np.clip(((pts - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        inside |= np.linalg.norm(pts - (a + w[:, None] * ab), axis=1) <= radius
    assert inside.any(), "the ray misses the head"
    return pts[np.argmax(inside)]


def _capsule_ends(vol, pose: CameraPose) -> tuple[np.ndarray, np.ndarray, float]:
    import mujoco

    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, vol.quat)
    half = vol.size[1] * rot.reshape(3, 3)[:, 2] if vol.kind == "capsule" else np.zeros(3)
    return pose.to_camera(vol.pos - half), pose.to_camera(vol.pos + half), float(vol.size[0])


@pytest.mark.parametrize("source", ["synthetic", "cmu"])
def test_back_projected_depth_at_the_head_lands_on_the_head(sim, source):
    if source == "cmu":
        skeleton = clip_skeleton(bvh.load_bvh(shared_data("mocap", "cmu", "141_16_wave_hello.bvh"), fps=60))
        points = skeleton.at(1.0)
    else:
        points = synthetic_skeleton("wave").at(0.5)
    frame = sim.frame(points, 0.0)
    u, v = np.round(frame.keypoints_px[HEAD]).astype(int)
    seen = frame.intrinsics.back_project(u, v, frame.depth[v, u])
    head = frame.keypoints_cam[HEAD]
    sight = seen / np.linalg.norm(seen)
    assert np.linalg.norm(np.cross(head, sight)) < 0.012  # on the head point's line of sight (half a pixel)
    assert 0.0 < head[2] - seen[2] < 0.11  # the face, a few cm in front of the head point
    solids = [_capsule_ends(vol, frame.pose) for vol in body_volumes(points) if vol.name in ("head", "neck")]
    expected = _first_hit(frame.intrinsics.back_project(u, v, 1.0), solids)
    assert np.linalg.norm(seen - expected) < 0.01  # intrinsics, pose and render agree to a centimetre


# ---------------------------------------------------------------- noise


def test_noise_none_is_the_identity(body_depth):
    assert tofnoise.noise_preset("none").is_identity
    out = tofnoise.apply_noise(body_depth, tofnoise.NONE, np.random.default_rng(0))
    assert np.array_equal(out, body_depth) and out is not body_depth


def test_noise_none_frame_is_the_clean_render(sim, idle_points, body_depth):
    assert np.array_equal(sim.frame(idle_points).depth, body_depth)


def test_range_noise_grows_with_distance_on_a_flat_wall():
    rng = np.random.default_rng(3)
    stds = {}
    for distance in (1.0, 3.0):
        clean = wall_depth(distance)
        noisy = tofnoise.range_noise(clean, 0.001, 0.001, rng)
        err = (noisy - clean).astype(np.float64)
        assert abs(err.mean()) < 2e-4  # zero mean
        stds[distance] = err.std()
        assert stds[distance] == pytest.approx(tofnoise.sigma_at(distance, 0.001, 0.001), rel=0.05)
    assert stds[1.0] == pytest.approx(0.002, rel=0.05) and stds[3.0] == pytest.approx(0.010, rel=0.05)


def test_range_noise_follows_the_ray_length_off_axis():
    clean = wall_depth(3.0)
    scale = CameraSpec().intrinsics().ray_scale()
    assert scale[120, 160] == pytest.approx(1.0, abs=1e-4) and scale[0, 0] == pytest.approx(1.327, abs=0.002)
    err = (tofnoise.range_noise(clean, 0.001, 0.001, np.random.default_rng(5), scale) - clean).astype(np.float64)
    for rows, cols in ((slice(100, 140), slice(130, 190)), (slice(0, 40), slice(0, 60))):  # centre, corner
        s = float(scale[rows, cols].mean())
        assert err[rows, cols].std() == pytest.approx(tofnoise.sigma_at(3.0 * s, 0.001, 0.001) / s, rel=0.06)
    gated = tofnoise.range_gate(clean, 0.0, 3.5, scale)  # 3.5 m along the ray: the corners are out of range
    assert gated[120, 160] == pytest.approx(3.0, abs=1e-3) and gated[0, 0] == 0.0


def _step_image() -> np.ndarray:
    d = np.full((60, 80), 4.0, dtype=np.float32)
    d[20:40, 30:50] = 2.0
    return d


def test_flying_pixels_only_at_edges_between_the_two_surfaces():
    clean = _step_image()
    out = tofnoise.flying_pixels(clean, 1.0, 0.1, np.random.default_rng(0))
    changed = out != clean
    ring = np.zeros_like(changed)
    ring[19:41, 29:51] = True
    ring[21:39, 31:49] = False  # the 1-pixel band on both sides of the square's outline
    assert changed.any() and not (changed & ~ring).any()
    assert changed[ring].mean() > 0.95  # every edge pixel mixes (probability 1)
    assert ((out[changed] > 2.0) & (out[changed] < 4.0)).all()
    assert ((out[changed] > 2.2) & (out[changed] < 3.8)).mean() > 0.7  # spread over the gap, not snapped


def test_flying_pixels_on_a_body_follow_its_outline(body_depth):
    edge = tofnoise.edge_mask(body_depth, 0.1)
    lo, hi = tofnoise.neighbourhood_span(body_depth)
    out = tofnoise.flying_pixels(body_depth, 0.3, 0.1, np.random.default_rng(1))
    changed = out != body_depth
    assert not (changed & ~edge).any()
    assert changed[edge].mean() == pytest.approx(0.3, abs=0.05)
    assert ((out[changed] >= lo[changed]) & (out[changed] <= hi[changed])).all()
    assert edge.mean() < 0.1  # edges are a thin outline, not the image


def test_dropout_fraction_matches_the_setting():
    clean = np.full((240, 320), 2.0, dtype=np.float32)
    for p in (0.01, 0.05):
        out = tofnoise.dropouts(clean, p, np.random.default_rng(2))
        assert (out == 0).mean() == pytest.approx(p, abs=5 * math.sqrt(p * (1 - p) / clean.size))
        assert np.array_equal(out[out > 0], clean[out > 0])


def test_no_return_outside_the_range():
    d = np.array([[0.1, 0.5, 4.9, 5.1, 0.0]], dtype=np.float32)
    assert tofnoise.range_gate(d, 0.25, 5.0).tolist() == [[0.0, 0.5, pytest.approx(4.9), 0.0, 0.0]]
    assert np.array_equal(tofnoise.range_gate(d, 0.0, 0.0), d)  # 0: no limit


def test_default_noise_is_seeded_and_keeps_no_return_at_zero(body_depth):
    noise = tofnoise.ToFNoise()
    a = tofnoise.apply_noise(body_depth, noise, np.random.default_rng(7))
    b = tofnoise.apply_noise(body_depth, noise, np.random.default_rng(7))
    c = tofnoise.apply_noise(body_depth, noise, np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.dtype == np.float32 and np.isfinite(a).all() and (a >= 0).all()
    assert (a == 0).mean() == pytest.approx(noise.pixel_dropout, abs=0.005)
    assert a.max() <= noise.max_range_m


def test_bad_depth_images_and_settings_are_refused():
    rng = np.random.default_rng(0)
    for bad in (np.zeros((2, 3, 3), np.float32), np.array([[1.0, np.nan]]), np.array([[1, 2]]),
                np.array([[-1.0]])):
        with pytest.raises(ValueError):
            tofnoise.apply_noise(bad, tofnoise.ToFNoise(), rng)
    for kw in ({"pixel_dropout": 1.5}, {"sigma_0_m": -0.1}, {"max_range_m": float("nan")},
               {"min_range_m": 3.0, "max_range_m": 2.0}):
        with pytest.raises(ValueError):
            tofnoise.ToFNoise(**kw)
    with pytest.raises(ValueError, match="default"):
        tofnoise.noise_preset("loud")


# ---------------------------------------------------------------- body


def test_quaternions_match_mujoco_and_capsules_span_their_joints():
    import mujoco

    rng = np.random.default_rng(4)
    for _ in range(20):
        d = rng.normal(size=3)
        m = frame_z(d / np.linalg.norm(d))
        out = np.zeros(9)
        mujoco.mju_quat2Mat(out, mat_to_quat(m))
        assert np.allclose(out.reshape(3, 3), m, atol=1e-9)
    a, b = np.array([0.1, 0.2, 1.4]), np.array([0.3, -0.1, 1.1])
    cap = capsule("x", a, b, 0.04)
    axis = np.zeros(9)
    mujoco.mju_quat2Mat(axis, cap.quat)
    z = axis.reshape(3, 3)[:, 2]
    assert np.allclose(cap.pos + cap.size[1] * z, b) and np.allclose(cap.pos - cap.size[1] * z, a)


def test_body_volumes_follow_the_plan(idle_points):
    vols = body_volumes(idle_points)
    assert [(v.name, v.kind) for v in vols] == list(BODY_PLAN)
    assert all(np.isfinite(v.pos).all() and (v.size >= 0).all() for v in vols)
    with pytest.raises(ValueError, match="left_knee"):
        body_volumes({k: p for k, p in idle_points.items() if k != "left_knee"})


def test_clip_skeleton_has_knees_between_hips_and_ankles(bandai_tpose):
    sk = clip_skeleton(bandai_tpose(frames=3))
    assert sk.names == SKELETON_POINTS and sk.points.shape == (3, len(SKELETON_POINTS), 3)
    p = sk.at(0.01)
    for side in ("left", "right"):
        assert p[f"{side}_ankle"][2] < p[f"{side}_knee"][2] < p[f"{side}_hip"][2]
    unknown = bvh.Clip(bandai_tpose().joints, bandai_tpose().motion, 1 / 30, 0.01, "unknown")
    with pytest.raises(bvh.BVHError, match="CMU or Bandai"):
        clip_skeleton(unknown)


# ---------------------------------------------------------------- offline entry


def test_render_synthetic_needs_no_data():
    frames = list(render_synthetic(0.1, gesture="wave", rate_hz=20.0, seed=1))
    assert [f.t for f in frames] == [0.0, 0.05, 0.1]
    for f in frames:
        assert f.depth.shape == (240, 320) and f.names == bvh.DESCRIPTORS
        assert f.keypoints_cam.shape == (9, 3) and (f.keypoints_cam[:, 2] > 2.0).all()


@pytest.mark.parametrize("clip", [("cmu", "141_16_wave_hello.bvh"),
                                  ("bandai_namco", "dataset-2_wave-right-hand_normal_001.bvh")])
def test_render_clip_frames_carry_their_truth(clip, room_depth):
    path = shared_data("mocap", *clip)
    frames = list(render_clip(path, fps=60 if clip[0] == "cmu" else None, noise="default", seed=0, n=3))
    assert len(frames) == 3 and [f.t for f in frames] == pytest.approx([0.0, 1 / 30, 2 / 30])
    track = bvh.descriptor_track(bvh.load_bvh(path, fps=60 if clip[0] == "cmu" else None), rate=30.0,
                                 anchor="follow", n=3)
    for f, truth in zip(frames, track.points):
        assert np.allclose(f.keypoints_world, truth, atol=1e-9)  # the stack's own descriptors
        uv = f.keypoints_px
        assert ((uv >= 0) & (uv < [320, 240])).all()  # the whole person is in view
        assert 0.03 < body_mask(f.depth, room_depth).mean() < 0.15  # the body's pixels


def test_render_clip_refuses_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        render_clip(tmp_path / "nope.bvh")
