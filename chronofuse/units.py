"""Units shared by both packages (docs/CONTRACTS.md "Units and conventions"), importable without torch.

Times are integer microseconds (int64 µs) in data and code; command-line flags give milliseconds, read by
`ms_to_us` as exact decimals and rounded half up to the nearest µs (``33.333`` → 33333 µs, ``33.33`` → 33330 µs,
``0.0005`` → 1 µs).
"""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal, InvalidOperation

from chronofuse.errors import InputError

__all__ = ["DEFAULT_PERIOD_US", "ms_to_us"]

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
