"""Event representations fed to the detectors.

`stacked_histogram` is RVT's "stacked histogram" (Gehrig & Scaramuzza, CVPR 2023, `StackedHistogram`):
2 polarities × `nbins` temporal bins over the window, bin = floor(nbins·(t − t_first)/(t_last − t_first)) clamped
to nbins−1 (t_first/t_last: first and last event *in the window*), counts clipped at `count_cutoff`,
channel = polarity·nbins + bin. Output (2·nbins, H, W) uint8.
"""

from __future__ import annotations

import numpy as np

from chronofuse.errors import InputError
from chronofuse.io import EVENT_DTYPE

__all__ = ["COUNT_CUTOFF", "HISTOGRAM_CHANNELS", "NBINS", "stacked_histogram"]

#: RVT defaults
NBINS = 10
COUNT_CUTOFF = 10
#: channels of the stacked histogram with the default bins: 2 polarities × NBINS (channel = polarity·NBINS + bin)
HISTOGRAM_CHANNELS = 2 * NBINS


def stacked_histogram(events: np.ndarray, height: int, width: int, nbins: int = NBINS,
                      count_cutoff: int = COUNT_CUTOFF) -> np.ndarray:
    """RVT stacked histogram of one window of events (`EVENT_DTYPE`, sorted by t).

    Returns a (2·nbins, height, width) uint8 array; an empty window gives zeros.
    """
    if events.dtype != EVENT_DTYPE:
        raise InputError(f"stacked_histogram: expected EVENT_DTYPE events, got {events.dtype}")
    if nbins < 1 or not 1 <= count_cutoff <= 255:
        raise InputError(f"stacked_histogram: need nbins >= 1 and 1 <= count_cutoff <= 255 "
                         f"(got {nbins}, {count_cutoff})")
    out = np.zeros((2 * nbins, height, width), dtype=np.uint8)
    n = events.size
    if n == 0:
        return out
    t = events["t"]
    t0 = t[0]
    span = max(int(t[-1] - t0), 1)
    b = ((t - t0).astype(np.float64) * nbins / span).astype(np.int64)  # floor of a non-negative value
    np.minimum(b, nbins - 1, out=b)
    x = events["x"].astype(np.int64)
    y = events["y"].astype(np.int64)
    if x.max() >= width or y.max() >= height:
        raise InputError(f"stacked_histogram: event outside {width}x{height}")
    ch = events["p"].astype(np.int64) * nbins + b
    flat = (ch * height + y) * width + x
    counts = np.bincount(flat, minlength=2 * nbins * height * width)
    np.minimum(counts, count_cutoff, out=counts)
    out[...] = counts.reshape(2 * nbins, height, width)
    return out
