"""Procedural, render-free luminance inputs for the simulator's benchmark, demo and tests (pure numpy/scipy).

`smooth_texture` is a periodic smoothed-noise texture with a chosen log-contrast; `TexturedPan` shifts it by a
fixed number of pixels per frame (the "textured pan" of the benchmark); `MovingDisc` is a rendered-like scene
(static low-contrast background, one textured disc moving across it), sampled at arbitrary times.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter


def smooth_texture(height: int, width: int, sigma_px: float = 12.0, log_std: float = 0.3, mean: float = 0.3,
                   seed: int = 0) -> np.ndarray:
    """Periodic smoothed-noise luminance texture, float32 (height, width) in (0, 1].

    White Gaussian noise is blurred with a Gaussian of `sigma_px` px (wrap-around, so the texture tiles), scaled
    to a log-luminance std of `log_std` around log(`mean`), exponentiated and clipped to ≤ 1.
    """
    rng = np.random.default_rng(seed)
    z = gaussian_filter(rng.standard_normal((height, width)), sigma_px, mode="wrap")
    z = (z - z.mean()) / max(float(z.std()), 1e-12)
    return np.minimum(np.exp(np.log(mean) + log_std * z), 1.0).astype(np.float32)


class TexturedPan:
    """Frames of a `smooth_texture` panning left by `px_per_frame` px per frame (wraps around the texture).

    Args:
        height, width: frame size (px).
        px_per_frame: integer shift per frame (px).
        texture_width: width of the periodic texture (px, default 2·width).
        **texture_kw: passed to `smooth_texture`.
    """

    def __init__(self, height: int, width: int, px_per_frame: int = 1, texture_width: int | None = None,
                 **texture_kw: float) -> None:
        self.height, self.width, self.px_per_frame = int(height), int(width), int(px_per_frame)
        tw = int(texture_width or 2 * width)
        tex = smooth_texture(height, tw, **texture_kw)
        self._tex2 = np.concatenate([tex, tex], axis=1)
        self._tw = tw

    def frame(self, k: int) -> np.ndarray:
        """Frame number `k` as a contiguous float32 (H, W) array."""
        o = (k * self.px_per_frame) % self._tw
        return np.ascontiguousarray(self._tex2[:, o:o + self.width])


class MovingDisc:
    """Rendered-like frames: a smooth, low-contrast static background ("sky") with one textured disc moving across
    it at constant speed (wrapping around), sampled at any time — most pixels change little, as in a rendering.

    Args:
        height, width: frame size (px).
        radius_px: disc radius (px).
        speed_px_per_ms: horizontal disc speed (px/ms); the disc's centre row is the frame's middle row.
        seed: texture seed (background and disc).
    """

    def __init__(self, height: int, width: int, radius_px: float = 30.0, speed_px_per_ms: float = 0.4,
                 seed: int = 0) -> None:
        self.height, self.width = int(height), int(width)
        self.radius_px, self.speed = float(radius_px), float(speed_px_per_ms)
        self._bg = smooth_texture(height, width, sigma_px=40.0, log_std=0.05, mean=0.6, seed=seed)
        side = int(2 * radius_px) + 2
        self._disc = smooth_texture(side, side, sigma_px=3.0, log_std=0.5, mean=0.15, seed=seed + 1)
        yy, xx = np.mgrid[0:height, 0:width]
        self._yy, self._xx = yy.astype(np.float32), xx.astype(np.float32)

    def frame(self, t_us: int) -> np.ndarray:
        """The frame at time `t_us` (µs) as a contiguous float32 (H, W) array."""
        cx = (self.speed * t_us * 1e-3) % (self.width + 2 * self.radius_px) - self.radius_px
        cy = 0.5 * self.height
        out = self._bg.copy()
        inside = (self._xx - cx) ** 2 + (self._yy - cy) ** 2 <= self.radius_px ** 2
        side = self._disc.shape[0]
        u = np.clip((self._xx[inside] - cx + self.radius_px).astype(np.int64), 0, side - 1)
        v = np.clip((self._yy[inside] - cy + self.radius_px).astype(np.int64), 0, side - 1)
        out[inside] = self._disc[v, u]
        return out
