"""Test-only sources and writers for the generate/timewarp/export/inspect tests (not a test module).

`FakeSource` replaces the MuJoCo renderer in orchestration tests: a bright square crossing a dark frame at a speed
proportional to the job's speed multiplier, with exact boxes. `write_tiny_sequence` writes one sequence folder in
the simbench layout with `chronofuse.io` (tests get it as the ``tiny_sequence`` fixture of ``conftest.py``);
`tiny_config` is the small generation config those tests share.

This module is importable as ``fakes`` because pytest puts ``tests/helpers`` on ``sys.path`` (``pythonpath`` in
pyproject.toml); pool workers inherit that path. The sources and their factories must stay module-level here:
generation workers load them by name (``source_factory="fakes:slow_fake_source"``) and pickle jobs that refer to
them, which a fixture or a class defined inside a test cannot be.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np

from chronofuse.io import BBOX_DTYPE, make_events, save_labels, write_events

if TYPE_CHECKING:
    from simbench.generate import GenerateConfig

#: the fast source (`FakeSource`) as a generation worker loads it
FAKE = "fakes:fake_source"


def tiny_config(**kw) -> GenerateConfig:
    """A tiny generation config (2 speeds × 3 sequences of 0.2 s at 40×32); keyword arguments override
    `simbench.generate.make_config`'s."""
    from simbench.generate import make_config  # not at import: conftest.py imports this module for every test

    args = dict(scene="mixed", speeds=[1, 1.5], sequences=3, duration_s=0.2, splits=[0.34, 0.33, 0.33],
                resolution="40x32", seed=7, dvs="noisy")
    args.update(kw)
    return make_config(**args)


class FakeSource:
    """SequenceSource-like test source (seeded square, analytic motion p_k(t) = p(k·t))."""

    def __init__(self, job) -> None:
        c = job.config
        self.w, self.h, self.dur = c["width"], c["height"], c["duration_us"]
        self.label_hz, self.speed = c["label_hz"], job.speed
        rng = np.random.default_rng(job.scene_seed)
        self.x0, self.y0 = rng.uniform(0, self.w / 2), rng.uniform(0, self.h / 2)
        self.vx, self.vy = rng.uniform(20, 60), rng.uniform(-20, 20)  # px/s at speed 1
        self.side = 8.0
        self.meta = {"camera": {"fx": 50.0, "fy": 50.0, "cx": self.w / 2, "cy": self.h / 2},
                     "objects": [{"class": "drone", "archetype": "fake", "track_id": 1}], "fake": True}

    def _pos(self, t_us: int) -> tuple[float, float]:
        s = self.speed * t_us / 1e6
        return (self.x0 + self.vx * s) % (self.w - self.side), (self.y0 + self.vy * s) % (self.h - self.side)

    def sample_times(self, lambda_px: float = 1.0, **_):
        dt = int(max(1000, 1e6 * lambda_px / (80 * self.speed)))
        t = 0
        while t <= self.dur:
            yield t
            t += dt

    def render(self, t_us: int, rgb: bool = False):
        x, y = self._pos(t_us)
        yy, xx = np.mgrid[0:self.h, 0:self.w]
        inside = (xx >= x) & (xx < x + self.side) & (yy >= y) & (yy < y + self.side)
        lum = np.where(inside, 0.9, 0.1).astype(np.float32)
        out = None
        if rgb:
            out = np.repeat((lum * 255).astype(np.uint8)[..., None], 3, axis=2)
        return SimpleNamespace(luminance=lum, rgb=out)

    def label_times(self) -> np.ndarray:
        n = int(np.ceil(self.dur * self.label_hz / 1e6))
        t = np.rint(np.arange(n) * 1e6 / self.label_hz).astype(np.int64)
        return t[t < self.dur]

    def labels(self, t_us: int) -> np.ndarray:
        x, y = self._pos(t_us)
        b = np.zeros(1, BBOX_DTYPE)
        b["t"], b["x"], b["y"], b["w"], b["h"] = t_us, x, y, self.side, self.side
        b["class_id"], b["track_id"], b["class_confidence"] = 0, 1, 1.0
        return b

    def close(self) -> None:
        pass


def fake_source(job) -> FakeSource:
    return FakeSource(job)


def write_tiny_sequence(folder: Path, seed: int = 0, n_events: int = 5000, duration_us: int = 1_000_000,
                        width: int = 64, height: int = 48, label_hz: float = 20.0, speed: float = 1.0,
                        frames: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Random events + two moving tracks' boxes at `label_hz`; returns (events, labels)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, duration_us, n_events))
    ev = make_events(t, rng.integers(0, width, n_events), rng.integers(0, height, n_events),
                     rng.integers(0, 2, n_events))
    write_events(folder / "events.h5", ev, height, width, duration_us=duration_us)
    lt = np.rint(np.arange(0, duration_us, 1e6 / label_hz)).astype(np.int64)
    boxes = np.zeros(2 * lt.size, BBOX_DTYPE)
    boxes["t"] = np.repeat(lt, 2)
    boxes["track_id"] = np.tile([1, 2], lt.size)
    boxes["class_id"] = np.tile([0, 2], lt.size)
    boxes["x"] = np.where(boxes["track_id"] == 1, 2 + 30 * boxes["t"] / 1e6, 40 - 10 * boxes["t"] / 1e6)
    boxes["y"] = 10
    boxes["w"], boxes["h"], boxes["class_confidence"] = 6, 5, 1
    save_labels(folder / "labels.npy", boxes)
    (folder / "meta.json").write_text(json.dumps({"duration_us": duration_us, "speed": speed, "label_hz": label_hz,
                                                  "class_names": ["drone", "bird", "insect"]}))
    if frames:
        import h5py
        ft = np.arange(0, duration_us, 33333, dtype=np.int64)
        with h5py.File(folder / "frames.h5", "w") as f:
            f["frames"] = rng.integers(0, 255, (ft.size, height, width, 3), dtype=np.uint8)
            f["t"] = ft
    return ev, boxes


class SlowFakeSource(FakeSource):
    """`FakeSource` that sleeps 20 ms per render, so a test can kill a generator mid-run."""

    def render(self, t_us: int, rgb: bool = False):
        import time
        time.sleep(0.02)
        return super().render(t_us, rgb)


def slow_fake_source(job) -> SlowFakeSource:
    return SlowFakeSource(job)


class BlockingFakeSource(SlowFakeSource):
    """`SlowFakeSource` whose jobs after the first (``index >= 1``) never finish rendering: a generator running it
    completes exactly one sequence and then waits inside the next until it is interrupted (no race with the test)."""

    def __init__(self, job) -> None:
        super().__init__(job)
        self.index = job.index

    def render(self, t_us: int, rgb: bool = False):
        import time
        while self.index >= 1:
            time.sleep(0.05)
        return super().render(t_us, rgb)


def blocking_fake_source(job) -> BlockingFakeSource:
    return BlockingFakeSource(job)
