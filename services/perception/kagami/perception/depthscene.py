"""The simulated room of the depth camera: a MuJoCo model with a floor, a wall, the camera and the body.

Paper Section III's demonstrator stands in front of a time-of-flight camera. The scene's world
frame *is* the protocol's human frame (z up, x forward out of the person's chest, y to their
left, origin on the floor between the feet), so the ground-truth keypoints need no conversion.

* :class:`CameraSpec` — the camera: ``camera_distance_m`` (2.5 m) in front of the person on the
  +x axis at ``camera_height_m`` (1.2 m, a tripod at chest height), looking back along -x,
  tilted down by ``camera_pitch_deg`` (0); 320x240 pixels with a 70° horizontal field of view
  (square pixels, so about 55° vertical: the class of the Kinect v2's 70x60°, the Azure Kinect
  NFOV's 75x65° and the LUCID Helios2's 69x51°). From 2.5 m it sees 3.5 m across and 2.6 m
  high: a whole standing adult with raised arms.
* :class:`SceneSpec` — a floor (the plane z = 0) and a wall facing the camera
  ``wall_distance_m`` (4 m) from it, i.e. 1.5 m behind the person; both large enough to fill the
  view, so every pixel has a return in the clean render.
* The body: one MuJoCo mocap body per volume of :data:`~kagami.perception.humanbody.BODY_PLAN`
  (no joints, no collisions, nothing simulated). :meth:`DepthScene.pose` moves them to a frame's
  :func:`~kagami.perception.humanbody.body_volumes` (positions and orientations through the mocap
  arrays, sizes written into the model, so a capsule always spans exactly its two joints).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

os.environ.setdefault("MUJOCO_GL", "egl")  # read by mujoco at import: effective if imported first

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from .humanbody import BODY_PLAN, Kind, Volume  # noqa: E402
from .pinhole import CameraPose, Intrinsics  # noqa: E402

CAMERA_NAME = "tof"
ZNEAR_M = 0.02
ZFAR_M = 30.0
"""Clipping planes of the render (with ``statistic extent = 1`` these are metres)."""


@dataclass(frozen=True)
class CameraSpec:
    """The simulated ToF camera's image and mounting (each also usable as a service option)."""

    image_width: int = field(default=320, metadata={"help": "simulated depth camera: image width, pixels"})
    image_height: int = field(default=240, metadata={"help": "simulated depth camera: image height, pixels"})
    hfov_deg: float = field(default=70.0, metadata={
        "help": "simulated depth camera: horizontal field of view, degrees (square pixels)"})
    camera_distance_m: float = field(default=2.5, metadata={
        "help": "simulated depth camera: distance in front of the person (human-frame origin), metres"})
    camera_height_m: float = field(default=1.2, metadata={
        "help": "simulated depth camera: height above the floor, metres"})
    camera_pitch_deg: float = field(default=0.0, metadata={
        "help": "simulated depth camera: downward tilt, degrees"})

    def __post_init__(self) -> None:
        if not (16 <= self.image_width <= 4096 and 16 <= self.image_height <= 4096):
            raise ValueError(f"image size must be within 16..4096 pixels, got {self.image_width}x{self.image_height}")
        for name in ("hfov_deg", "camera_distance_m", "camera_height_m", "camera_pitch_deg"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"camera {name} must be finite")
        if not 10.0 <= self.hfov_deg <= 150.0:
            raise ValueError(f"camera hfov_deg must be within 10..150, got {self.hfov_deg}")
        if not self.camera_distance_m > 0.3:
            raise ValueError(f"camera_distance_m must exceed 0.3 m, got {self.camera_distance_m}")
        if not -80.0 <= self.camera_pitch_deg <= 80.0:
            raise ValueError(f"camera_pitch_deg must be within -80..80, got {self.camera_pitch_deg}")

    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_hfov(self.image_width, self.image_height, self.hfov_deg)

    def pose(self) -> CameraPose:
        """World (human frame) -> optical frame."""
        return CameraPose.looking_along_minus_x(
            np.array([self.camera_distance_m, 0.0, self.camera_height_m]), self.camera_pitch_deg)


@dataclass(frozen=True)
class SceneSpec:
    """What surrounds the person."""

    wall_distance_m: float = field(default=4.0, metadata={
        "help": "simulated depth camera: horizontal distance from the camera to the wall behind the person, "
                "metres (0: no wall)"})
    floor: bool = field(default=True, metadata={"help": "simulated depth camera: render the floor"})

    def __post_init__(self) -> None:
        if not (math.isfinite(self.wall_distance_m) and self.wall_distance_m >= 0):
            raise ValueError(f"wall_distance_m must be a finite number >= 0, got {self.wall_distance_m!r}")


def _vec(v: np.ndarray | tuple[float, ...]) -> str:
    return " ".join(f"{float(x):.9g}" for x in v)


_INITIAL_SIZE: dict[Kind, str] = {"sphere": "0.1", "capsule": "0.05 0.1", "ellipsoid": "0.1 0.1 0.1"}


def scene_xml(camera: CameraSpec, scene: SceneSpec, plan: tuple[tuple[str, Kind], ...] = BODY_PLAN) -> str:
    """The MJCF of the room, the camera and one mocap body per volume of ``plan``."""
    pose = camera.pose()
    cam_to_world = pose.rotation.T  # columns: optical x (right), y (down), z (forward) in world
    right, up = cam_to_world[:, 0], -cam_to_world[:, 1]  # MuJoCo cameras: x right, y up, look along -z
    fovy = camera.intrinsics().vfov_deg
    off_w, off_h = max(camera.image_width, 640), max(camera.image_height, 480)
    geoms = []
    if scene.floor:
        geoms.append('<geom name="floor" type="plane" size="8 8 0.1"/>')
    if scene.wall_distance_m > 0:
        wall_x = camera.camera_distance_m - scene.wall_distance_m
        geoms.append(f'<geom name="wall" type="plane" pos="{wall_x:.9g} 0 4" xyaxes="0 1 0 0 0 1" size="10 6 0.1"/>')
    bodies = [f'<body name="{name}" mocap="true">'
              f'<geom name="{name}" type="{kind}" size="{_INITIAL_SIZE[kind]}"/></body>' for name, kind in plan]
    things = "\n    ".join(geoms + bodies)
    return f"""<mujoco model="tof-scene">
  <statistic extent="1" center="0 0 1"/>
  <visual>
    <global offwidth="{off_w}" offheight="{off_h}"/>
    <map znear="{ZNEAR_M}" zfar="{ZFAR_M}"/>
  </visual>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <camera name="{CAMERA_NAME}" pos="{_vec(pose.position)}" xyaxes="{_vec(right)} {_vec(up)}" fovy="{fovy:.9g}"/>
    {things}
  </worldbody>
</mujoco>
"""


class DepthScene:
    """The compiled room with a posable body (MuJoCo model + data); see :meth:`pose`."""

    def __init__(self, camera: CameraSpec = CameraSpec(), scene: SceneSpec = SceneSpec(),
                 plan: tuple[tuple[str, Kind], ...] = BODY_PLAN) -> None:
        self.camera = camera
        self.scene = scene
        self.plan = plan
        self.model = mujoco.MjModel.from_xml_string(scene_xml(camera, scene, plan))
        self.data = mujoco.MjData(self.model)
        self._mocap = [int(self.model.body_mocapid[self.model.body(name).id]) for name, _ in plan]
        self._geom = [self.model.geom(name).id for name, _ in plan]
        self._update()

    def _update(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)  # body and geom poses (mocap bodies follow mocap_*)
        mujoco.mj_camlight(self.model, self.data)  # the camera's pose (mj_kinematics leaves it at 0)

    def pose(self, volumes: tuple[Volume, ...]) -> None:
        """Move (and resize) the body's solids to ``volumes`` (same order and kinds as the plan)."""
        if len(volumes) != len(self.plan):
            raise ValueError(f"expected {len(self.plan)} volumes, got {len(volumes)}")
        for vol, (name, kind), mocap, geom in zip(volumes, self.plan, self._mocap, self._geom):
            if vol.name != name or vol.kind != kind:
                raise ValueError(f"volume {vol.name!r} ({vol.kind}) where the plan has {name!r} ({kind})")
            self.data.mocap_pos[mocap] = vol.pos
            self.data.mocap_quat[mocap] = vol.quat
            self.model.geom_size[geom] = vol.size
            self.model.geom_rbound[geom] = vol.rbound
        self._update()
