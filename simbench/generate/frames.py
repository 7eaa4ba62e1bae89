"""``frames.h5`` writer: RGB frames ``/frames`` (N, H, W, 3) uint8 and their times ``/t`` (N,) int64 µs.

Appended frame by frame (chunk = one frame, Blosc), so a sequence never sits whole in memory. No HDF5 timestamps are
stored (h5py's default ``track_times=False``), so the same frames give the same bytes.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import hdf5plugin
import numpy as np


class FramesWriter:
    """Append-only writer of ``frames.h5``; call `close` to finish (no rename: the caller writes in a temp folder)."""

    def __init__(self, path: str | Path, height: int, width: int) -> None:
        self.path = Path(path)
        self.height, self.width = int(height), int(width)
        self._f = h5py.File(self.path, "w")
        blosc = hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)
        self._frames = self._f.create_dataset("frames", shape=(0, self.height, self.width, 3),
                                              maxshape=(None, self.height, self.width, 3), dtype=np.uint8,
                                              chunks=(1, self.height, self.width, 3), **blosc)
        self._t = self._f.create_dataset("t", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
        self.count = 0

    def append(self, rgb: np.ndarray, t_us: int) -> None:
        """Add one (H, W, 3) uint8 RGB frame taken at `t_us`."""
        rgb = np.asarray(rgb)
        if rgb.shape != (self.height, self.width, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"frame must be ({self.height}, {self.width}, 3) uint8, got {rgb.shape} {rgb.dtype}")
        n = self.count + 1
        self._frames.resize((n, self.height, self.width, 3))
        self._frames[n - 1] = rgb
        self._t.resize((n,))
        self._t[n - 1] = int(t_us)
        self.count = n

    def close(self) -> None:
        self._f.close()


def frame_times(duration_us: int, hz: float) -> np.ndarray:
    """Frame times ``round(i * 1e6 / hz)`` µs in [0, duration_us)."""
    n = int(np.ceil(duration_us * hz / 1e6))
    t = np.rint(np.arange(n + 1, dtype=np.float64) * (1e6 / hz)).astype(np.int64)
    return t[t < duration_us]
