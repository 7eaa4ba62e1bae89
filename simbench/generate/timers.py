"""Named wall-clock timers for the pipeline stages (render / events / labels / io), stored in meta.json."""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Iterator


class StageTimers:
    """Accumulates `time.perf_counter` seconds per stage name: ``with timers("render"): ...``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[stage] = self.seconds.get(stage, 0.0) + time.perf_counter() - t0

    def as_dict(self) -> dict[str, float]:
        """Seconds per stage (rounded to µs)."""
        return {k: round(v, 6) for k, v in sorted(self.seconds.items())}
