"""Procedural, render-free luminance inputs for the simulator's benchmark, demo and tests (pure numpy/scipy).

`smooth_texture` is a periodic smoothed-noise texture with a chosen log-contrast; `TexturedPan` shifts it by a
fixed number of pixels per frame (the "textured pan" of the benchmark).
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
