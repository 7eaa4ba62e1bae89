"""Units shared by both packages (docs/CONTRACTS.md "Units and conventions"), importable without torch.

Times are integer microseconds (int64 µs) in data and code; command-line flags give milliseconds, read by
`ms_to_us` as exact decimals and rounded half up to the nearest µs (``33.333`` → 33333 µs, ``33.33`` → 33330 µs,
``0.0005`` → 1 µs).
"""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal, InvalidOperation

import numpy as np

from chronofuse.errors import InputError

__all__ = ["DEFAULT_PERIOD_US", "label_grid", "ms_to_us"]

#: 1/30 s rounded down to µs: the default window, stride and horizon of the data pipeline and the envs' step
DEFAULT_PERIOD_US = 33333


def ms_to_us(ms: float | str) -> int:
    """Milliseconds → integer µs, rounding half up (exact decimal arithmetic on the printed value)."""
    try:
        d = Decimal(str(ms))
    except (InvalidOperation, ValueError):
        raise InputError(f"not a number of milliseconds: {ms!r}") from None
    if not d.is_finite():
        raise InputError(f"not a finite number of milliseconds: {ms!r}")
    return int((d * 1000).quantize(Decimal(1), rounding=ROUND_HALF_UP))


def label_grid(duration_us: int, label_hz: float) -> np.ndarray:
    """The label times (int64 µs) of a synthetic sequence: round(i·1e6/label_hz) over [0, duration_us).

    Every grid time is a ground-truth frame, with or without boxes, so empty frames count in evaluation."""
    if not label_hz > 0:
        raise InputError(f"label_hz must be > 0, got {label_hz}")
    n = int(np.ceil(int(duration_us) * float(label_hz) / 1e6 - 1e-9))
    t = np.round(np.arange(n) * 1e6 / float(label_hz)).astype(np.int64)
    return t[t < int(duration_us)]
