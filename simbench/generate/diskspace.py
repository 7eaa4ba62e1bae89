"""Free-space check against a conservative size estimate of the jobs still to run.

The estimate uses an event rate per pixel and per second that grows linearly with the speed, Blosc-compressed
bytes per event, and the size of the labels and optional frames. Constants were measured on the default recipe
(``mixed``, 320×240, realistic DVS) and padded by `SAFETY`: they are an upper-bound guess, not a
prediction of the exact size.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Sequence

from chronofuse.errors import InputError
from simbench.generate.plan import SequenceJob

#: events per pixel per second: BASE + PER_SPEED·k. Measured (benchmarks/bench_generate.py, mixed, seed 0,
#: 320×240, realistic DVS, 0.5 s per speed): 1.59 / 1.80 / 1.97 ev/px/s at k = 1 / 2 / 3 — padded generously,
#: since other scenes, seeds and camera rigs can produce more
EVENTS_PER_PX_S_BASE = 2.0
EVENTS_PER_PX_S_PER_SPEED = 0.5
#: compressed bytes per event in events.h5 (13 raw; measured ≈ 4.7 with Blosc lz4 + shuffle)
BYTES_PER_EVENT = 5.0
#: compressed bytes per RGB pixel (3 channels) in frames.h5 (measured ≈ 0.7 at 320×240)
BYTES_PER_RGB_PX = 1.5
#: bytes per box (labels.npy), boxes per label time (upper guess)
BYTES_PER_BOX, BOXES_PER_LABEL = 40, 8
#: multiplicative margin
SAFETY = 1.5


def estimate_job_bytes(job: SequenceJob) -> int:
    """Upper-guess size (bytes) of one sequence folder."""
    c = job.config
    px = int(c["width"]) * int(c["height"])
    dur_s = int(c["duration_us"]) / 1e6
    rate = EVENTS_PER_PX_S_BASE + EVENTS_PER_PX_S_PER_SPEED * job.speed
    ev = rate * px * dur_s * BYTES_PER_EVENT
    lab = BYTES_PER_BOX * BOXES_PER_LABEL * float(c["label_hz"]) * dur_s
    frames = px * BYTES_PER_RGB_PX * float(c["frames_hz"]) * dur_s if c["frames"] else 0.0
    return int(SAFETY * (ev + lab + frames) + 64 * 1024)


def estimate_bytes(jobs: Sequence[SequenceJob]) -> int:
    """Sum of `estimate_job_bytes`."""
    return sum(estimate_job_bytes(j) for j in jobs)


def check_free_space(out: Path, need_bytes: int) -> int:
    """Raise `InputError` when the file system holding `out` has less than `need_bytes` free; returns free bytes."""
    probe = Path(out)
    while not probe.exists():
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if free < need_bytes:
        raise InputError(f"not enough free disk space at {probe}: need ~{need_bytes / 1e9:.2f} GB (estimate), "
                         f"{free / 1e9:.2f} GB free")
    return free
