"""What both simbench envs share: the step period, the bound of time observations, the DVS preset argument."""

from __future__ import annotations

from typing import Any

from chronofuse.errors import InputError
from chronofuse.units import DEFAULT_PERIOD_US

#: one env step (µs): the 33.333 ms period of the data defaults
STRIDE_US = DEFAULT_PERIOD_US
#: upper bound of the time observations (µs): 1 h, far above any episode, finite for RL libraries
T_MAX_US = 3_600_000_000


def dvs_config(dvs: Any):
    """`DVSConfig` from a preset name ("clean", "noisy", "realistic"; `DVSConfig.preset`) or a `DVSConfig`
    (returned unchanged); anything else raises `InputError`."""
    from simbench.events import PRESETS, DVSConfig

    if isinstance(dvs, DVSConfig):
        return dvs
    if isinstance(dvs, str) and dvs in PRESETS:
        return DVSConfig.preset(dvs)
    raise InputError(f"dvs: expected one of {', '.join(PRESETS)} or a DVSConfig, got {dvs!r}")
