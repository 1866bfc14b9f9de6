"""A depth recording on disk: 16-bit PNGs, the intrinsics and the timestamps (``kagami depth record``,
``depth:rec:DIR``, ``kagami depth play``). No Zenoh.

Format of a recording folder::

    camera.json   {"format": "kagami-depth-recording/1", "width": W, "height": H,
                   "fx": …, "fy": …, "cx": …, "cy": …, "frame": "depth_camera", "unit": "mm"}
    frames.csv    index,t_s,file      (one row per frame; t_s = seconds since the first frame)
    000000.png …  one single-channel 16-bit PNG per frame: z-depth in millimetres, 0 = no return

Float32 (metre) frames are stored rounded to millimetres (the ``16UC1`` encoding: beyond 65.535 m
saturates, NaN is no return). ``frames.csv`` is written row by row, so a recorder stopped at any
moment leaves a readable recording. All frames share one image size and one set of intrinsics.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .pinhole import Intrinsics

FORMAT = "kagami-depth-recording/1"
CAMERA_FILE = "camera.json"
INDEX_FILE = "frames.csv"


def to_millimetres(pixels: np.ndarray) -> np.ndarray:
    """uint16 millimetres as they are; float32 metres rounded (NaN/negative -> 0, saturating)."""
    p = np.asarray(pixels)
    if p.dtype == np.uint16:
        return p
    m = np.nan_to_num(p.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.round(m * 1000.0), 0, 65535).astype(np.uint16)


def _intrinsics_json(k: Intrinsics, frame: str) -> dict[str, object]:
    return {"format": FORMAT, "width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx,
            "cy": k.cy, "frame": frame, "unit": "mm"}


class RecordingWriter:
    """Appends frames to a new recording folder (refuses a folder that already holds one)."""

    def __init__(self, folder: str | Path, frame: str = "depth_camera") -> None:
        self.folder = Path(folder)
        if (self.folder / INDEX_FILE).exists():
            raise ValueError(f"{self.folder} already holds a depth recording")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.frame = frame
        self.intrinsics: Intrinsics | None = None
        self.count = 0
        self.skipped = 0
        self._t0: float | None = None
        self._index = open(self.folder / INDEX_FILE, "w", newline="")  # noqa: SIM115 - closed in close()
        self._csv = csv.writer(self._index)
        self._csv.writerow(["index", "t_s", "file"])

    def add(self, pixels: np.ndarray, intrinsics: Intrinsics, t: float) -> bool:
        """Write one frame taken at ``t`` (s, any origin); False (counted in ``skipped``) for a frame whose
        size or intrinsics differ from the first one's."""
        if self.intrinsics is None:
            self.intrinsics = intrinsics
            (self.folder / CAMERA_FILE).write_text(json.dumps(_intrinsics_json(intrinsics, self.frame), indent=1))
            self._t0 = t
        elif intrinsics != self.intrinsics or np.shape(pixels) != (intrinsics.height, intrinsics.width):
            self.skipped += 1
            return False
        name = f"{self.count:06d}.png"
        if not cv2.imwrite(str(self.folder / name), to_millimetres(pixels)):
            raise OSError(f"cannot write {self.folder / name}")
        self._csv.writerow([self.count, f"{t - (self._t0 or 0.0):.6f}", name])
        self._index.flush()
        self.count += 1
        return True

    def close(self) -> None:
        self._index.close()


@dataclass(frozen=True)
class Recording:
    """A recording folder opened for reading: intrinsics, frame times (s from the first) and files."""

    folder: Path
    intrinsics: Intrinsics
    times: np.ndarray
    files: tuple[str, ...]
    frame: str = "depth_camera"

    @classmethod
    def open(cls, folder: str | Path) -> Recording:
        """Read ``camera.json`` and ``frames.csv`` (ValueError / FileNotFoundError saying what is wrong)."""
        root = Path(folder)
        if not root.is_dir():
            raise FileNotFoundError(f"{root} is not a folder")
        try:
            meta = json.loads((root / CAMERA_FILE).read_text())
        except FileNotFoundError:
            raise FileNotFoundError(f"no {CAMERA_FILE} in {root} (not a depth recording)") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"{CAMERA_FILE} is not JSON: {exc}") from None
        if meta.get("format") != FORMAT:
            raise ValueError(f"{CAMERA_FILE} is not a {FORMAT} file")
        try:
            intr = Intrinsics(int(meta["width"]), int(meta["height"]), float(meta["fx"]), float(meta["fy"]),
                              float(meta["cx"]), float(meta["cy"]))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{CAMERA_FILE} lacks intrinsics ({exc})") from None
        with open(root / INDEX_FILE, newline="") as f:
            rows = list(csv.DictReader(f))
        if not rows:
            raise ValueError(f"{INDEX_FILE} in {root} lists no frames")
        times = np.array([float(r["t_s"]) for r in rows])
        if not (np.all(np.isfinite(times)) and np.all(np.diff(times) > 0)):
            raise ValueError(f"{INDEX_FILE}: frame times must increase")
        files = tuple(r["file"] for r in rows)
        for name in files:
            if Path(name).name != name or not (root / name).is_file():
                raise ValueError(f"{INDEX_FILE} names a missing or outside file {name!r}")
        return cls(root, intr, times - times[0], files, str(meta.get("frame", "depth_camera")))

    def __len__(self) -> int:
        return len(self.files)

    def pixels(self, k: int) -> np.ndarray:
        """Frame ``k``: (H, W) uint16 millimetres (ValueError for a file that is not such a PNG)."""
        img = cv2.imread(str(self.folder / self.files[k]), cv2.IMREAD_UNCHANGED)
        if img is None or img.dtype != np.uint16 or img.shape != (self.intrinsics.height, self.intrinsics.width):
            raise ValueError(f"{self.files[k]} is not a {self.intrinsics.width}x{self.intrinsics.height} "
                             "16-bit depth PNG")
        return img
