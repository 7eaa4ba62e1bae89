"""Tiny synthetic sequences in the simbench layout, for tests, benchmarks and smoke runs.

Bright squares move at constant velocity (bouncing off the borders) over a dark background; a pixel newly covered
by a square fires an ON event, a pixel newly uncovered an OFF event (one per 1 ms tick, time uniformly jittered
within the tick), plus uniform background noise. Labels are the exact square boxes at `label_hz`
(t_j = round(j·10⁶ / label_hz) µs). Everything is drawn from `seed`. This is *not* the MuJoCo simulator of
`simbench`; it only exercises the data and training code.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from chronofuse.io import BBOX_DTYPE, make_events, save_labels, write_events
from chronofuse.classes import NUM_SYNTHETIC_CLASSES, SYNTHETIC_CLASSES
from chronofuse.fileio import atomic_write_json

__all__ = ["toy_sequence", "write_toy_dataset", "write_toy_sequence"]


def _positions(p0: np.ndarray, v: np.ndarray, t_s: np.ndarray, lo: float, hi: np.ndarray) -> np.ndarray:
    """Bouncing positions (T, 2) in [lo, hi] for p(t) = p0 + v·t with reflections."""
    span = hi - lo
    u = (p0 - lo)[None, :] + v[None, :] * t_s[:, None]
    u = np.mod(u, 2 * span)
    return lo + np.where(u > span, 2 * span - u, u)


def toy_sequence(height: int = 64, width: int = 64, duration_us: int = 1_000_000, label_hz: float = 60.0,
                 n_objects: int = 2, num_classes: int = NUM_SYNTHETIC_CLASSES, seed: int = 0, noise_hz: float = 0.2,
                 speed_px_s: tuple[float, float] = (30.0, 90.0)) -> tuple[np.ndarray, np.ndarray, dict]:
    """(events EVENT_DTYPE, labels BBOX_DTYPE, meta dict) of one toy sequence."""
    rng = np.random.default_rng(seed)
    size = rng.integers(max(4, min(height, width) // 8), max(5, min(height, width) // 3) + 1, n_objects)
    cls = rng.integers(0, num_classes, n_objects)
    hi = np.stack([width - size, height - size], axis=1).astype(np.float64)
    p0 = rng.uniform(0, 1, (n_objects, 2)) * hi
    ang = rng.uniform(0, 2 * np.pi, n_objects)
    spd = rng.uniform(*speed_px_s, n_objects)
    vel = np.stack([np.cos(ang), np.sin(ang)], axis=1) * spd[:, None]
    n_ms = int(duration_us) // 1000
    t_ms = np.arange(n_ms + 1) / 1000.0
    pos = [_positions(p0[o], vel[o], t_ms, 0.0, hi[o]) for o in range(n_objects)]
    ts, xs, ys, ps = [], [], [], []

    def mask(m: int) -> np.ndarray:
        img = np.zeros((height, width), bool)
        for o in range(n_objects):
            x0, y0 = np.round(pos[o][m]).astype(int)
            img[y0:y0 + size[o], x0:x0 + size[o]] = True
        return img

    prev = mask(0)
    for m in range(1, n_ms + 1):
        cur = mask(m)
        for pol, changed in ((1, cur & ~prev), (0, prev & ~cur)):
            yy, xx = np.nonzero(changed)
            if yy.size:
                ts.append(rng.integers((m - 1) * 1000 + 1, m * 1000, yy.size, endpoint=True))
                xs.append(xx), ys.append(yy), ps.append(np.full(yy.size, pol))
        prev = cur
    n_noise = rng.poisson(noise_hz * height * width * duration_us / 1e6)
    if n_noise:
        ts.append(rng.integers(0, duration_us, n_noise)), xs.append(rng.integers(0, width, n_noise))
        ys.append(rng.integers(0, height, n_noise)), ps.append(rng.integers(0, 2, n_noise))
    t = np.concatenate(ts) if ts else np.zeros(0, np.int64)
    t = np.minimum(t, duration_us - 1)
    order = np.argsort(t, kind="stable")
    cat = (lambda a: np.concatenate(a)[order] if a else np.zeros(0, np.int64))
    events = make_events(t[order], cat(xs), cat(ys), cat(ps))
    # labels at label_hz from the exact (float) positions
    n_lab = int(np.ceil(duration_us * label_hz / 1e6))
    t_lab = np.round(np.arange(n_lab) * 1e6 / label_hz).astype(np.int64)
    t_lab = t_lab[t_lab < duration_us]
    labels = np.zeros(t_lab.size * n_objects, dtype=BBOX_DTYPE)
    for j, tl in enumerate(t_lab):
        for o in range(n_objects):
            x0, y0 = _positions(p0[o], vel[o], np.array([tl / 1e6]), 0.0, hi[o])[0]
            labels[j * n_objects + o] = (tl, x0, y0, size[o], size[o], cls[o], o, 1.0)
    meta = {"generator": "chronofuse.data.synthetic.toy_sequence", "seed": int(seed), "duration_us": int(duration_us),
            "label_hz": float(label_hz), "height": int(height), "width": int(width),
            "class_names": list(SYNTHETIC_CLASSES[:num_classes]) if num_classes <= NUM_SYNTHETIC_CLASSES else
            [f"class{i}" for i in range(num_classes)],
            "objects": [{"class_id": int(cls[o]), "track_id": o, "size_px": int(size[o])} for o in range(n_objects)]}
    return events, labels, meta


def write_toy_sequence(folder: str | Path, **kwargs) -> Path:
    """Write one toy sequence folder (events.h5, labels.npy, meta.json); kwargs go to `toy_sequence`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    events, labels, meta = toy_sequence(**kwargs)
    write_events(folder / "events.h5", events, meta["height"], meta["width"], duration_us=meta["duration_us"])
    save_labels(folder / "labels.npy", labels)
    atomic_write_json(folder / "meta.json", meta)
    return folder


def write_toy_dataset(root: str | Path, splits: dict[str, int] | None = None, speeds: tuple[str, ...] = ("1",),
                      seed: int = 0, **kwargs) -> Path:
    """A toy dataset ``ROOT/speed_<k>x/<split>/seq_<i>`` (same scene seed for every speed; speed k multiplies
    object velocities by k)."""
    root = Path(root)
    splits = {"train": 2, "val": 1} if splits is None else splits
    base = kwargs.pop("speed_px_s", (30.0, 90.0))
    for k in speeds:
        for si, (split, n) in enumerate(sorted(splits.items())):
            for i in range(n):
                write_toy_sequence(root / f"speed_{k}x" / split / f"seq_{i:03d}", seed=seed * 1000 + si * 100 + i,
                                   speed_px_s=(base[0] * float(k), base[1] * float(k)), **kwargs)
    (root / "dataset.json").write_text(json.dumps({"generator": "chronofuse.data.synthetic", "seed": seed,
                                                   "splits": splits, "speeds": list(speeds)}, indent=2))
    return root
