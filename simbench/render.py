"""MuJoCo off-screen rendering (EGL; Mesa llvmpipe on CPU machines): RGB, linear luminance, segmentation.

``MUJOCO_GL`` is set to ``egl`` (unless already set) before mujoco is imported; worker processes that import this
module get the same. Shadows, reflections and multisampling are off by default (about 10x faster on llvmpipe).

Luminance for the event simulator: the renderer writes sRGB-encoded 8-bit colour; we undo the sRGB transfer curve
(IEC 61966-2-1) per channel and take Rec. 709 luminance Y = 0.2126 R + 0.7152 G + 0.0722 B, float32 in [0, 1].

Camera model: pinhole, square pixels, principal point at the image centre; pixel (i, j) covers [j, j+1) x [i, i+1)
(x right, y down, origin top-left). fx = fy = (W / 2) / tan(hfov / 2); MuJoCo's vertical fovy is derived from it.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import asdict, dataclass  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from simbench.assets import STATIC_GROUP  # noqa: E402

RESOLUTIONS = {"320x240": (320, 240), "640x480": (640, 480), "1280x720": (1280, 720)}


def _srgb_lut() -> np.ndarray:
    c = np.arange(256, dtype=np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin.astype(np.float32)


SRGB_TO_LINEAR = _srgb_lut()
_LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)


def rgb_to_luminance(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 sRGB -> (H, W) float32 linear luminance in [0, 1]."""
    lin = SRGB_TO_LINEAR[rgb]
    return np.clip(lin @ _LUMA, 0.0, 1.0).astype(np.float32)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (see module docstring); fov in degrees."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    hfov_deg: float
    vfov_deg: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> "Intrinsics":
        th = np.tan(np.deg2rad(hfov_deg) / 2)
        f = (width / 2) / th
        vfov = float(np.rad2deg(2 * np.arctan((height / 2) / f)))
        return cls(width, height, float(f), float(f), width / 2.0, height / 2.0, float(hfov_deg), vfov)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["fov"] = self.hfov_deg
        d["K"] = [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]]
        return d

    def project(self, p_cv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (N, 3) points in the OpenCV camera frame (x right, y down, z forward) -> (N, 2) px, depth."""
        z = p_cv[..., 2]
        zz = np.where(z > 1e-9, z, np.nan)
        uv = np.stack([self.cx + self.fx * p_cv[..., 0] / zz, self.cy + self.fy * p_cv[..., 1] / zz], axis=-1)
        return uv, z


def camera_world_to_cv(data: mujoco.MjData, cam_id: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(R, c): p_cv = R @ (p_world - c) maps world points into the OpenCV camera frame of camera `cam_id`."""
    xmat = data.cam_xmat[cam_id].reshape(3, 3)  # columns: camera x (right), y (up), z (backwards) in world
    R = (xmat * np.array([1.0, -1.0, -1.0])).T
    return R, data.cam_xpos[cam_id].copy()


@dataclass(frozen=True)
class RenderSettings:
    """Render quality switches (defaults: the fast settings)."""

    shadows: bool = False
    reflections: bool = False
    multisamples: int = 0
    skybox: bool = True
    haze: bool = True


class FrameRenderer:
    """Off-screen RGB and segmentation renderer for one model and resolution."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, settings: RenderSettings = RenderSettings()):
        model.vis.quality.offsamples = int(settings.multisamples)
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        if not settings.shadows:
            model.light_castshadow[:] = 0
        self.model = model
        self.width, self.height = width, height
        self.settings = settings
        self._r = mujoco.Renderer(model, height, width)
        self._seg = mujoco.Renderer(model, height, width)
        self._seg.enable_segmentation_rendering()
        for sc in (self._r.scene, self._seg.scene):
            sc.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(settings.shadows)
            sc.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = int(settings.reflections)
            sc.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = int(settings.skybox)
            sc.flags[mujoco.mjtRndFlag.mjRND_HAZE] = int(settings.haze)
        self._opt_all = mujoco.MjvOption()
        self._opt_all.geomgroup[STATIC_GROUP] = 1  # groups 3-5 are hidden by MuJoCo's default option
        self._opt_objects = mujoco.MjvOption()
        self._opt_objects.geomgroup[STATIC_GROUP] = 0

    def rgb(self, data: mujoco.MjData, camera: str = "cam") -> np.ndarray:
        """(H, W, 3) uint8 sRGB frame."""
        self._r.update_scene(data, camera=camera, scene_option=self._opt_all)
        return self._r.render()

    def segmentation(self, data: mujoco.MjData, camera: str = "cam", hide_static: bool = False) -> np.ndarray:
        """(H, W) int32 geom id per pixel (-1 = no geom / sky). `hide_static` hides scenery (geom group 3)."""
        self._seg.update_scene(data, camera=camera, scene_option=self._opt_objects if hide_static else self._opt_all)
        seg = self._seg.render()
        return np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1).astype(np.int32)

    def close(self) -> None:
        for r in (getattr(self, "_r", None), getattr(self, "_seg", None)):
            if r is not None:
                r.close()
        self._r = self._seg = None
