"""Export a dataset in our layout to RVT's preprocessed layout (Gehrig & Scaramuzza, CVPR 2023,
``scripts/genx/preprocess_dataset.py``), so RVT's own training code reads it::

    OUT/<split>/<seq>/event_representations_v2/stacked_histogram_dt=50_nbins=10/
        event_representations.h5   dataset "data" (N, 20, H, W) uint8, chunks (1, 20, H, W), Blosc zstd 1 + shuffle
        objframe_idx_2_repr_idx.npy   (F,) int64: label frame -> representation index
        timestamps_us.npy             (N,) int64: representation end times T (µs)
    OUT/<split>/<seq>/labels_v2/labels.npz         labels (BBOX_DTYPE, all frames), objframe_idx_2_label_idx (F,)
    OUT/<split>/<seq>/labels_v2/timestamps_us.npy  (F,) int64 label frame times

Timestamps as RVT: label frames are label times spaced by whole multiples of `label_period_ms` (RVT's jitter
tolerance 2 ms), starting at the first label time ≥ `align_ms`; representation end times T lie every `dt_ms` on a
grid through the label frames (RVT's linspace between frames, and backwards from the first frame), so every label
frame time *is* a representation time. Representation i covers events with ``T_i − dt ≤ t ≤ T_i`` (RVT's
``searchsorted(T−dt, 'left') .. searchsorted(T, 'right')``) and is `chronofuse.representations.stacked_histogram`
(2 polarities × 10 bins, counts clipped at 10, channel = p·10 + bin). Labels are cropped to the field of view and
zero-size boxes dropped (RVT's ``crop_to_fov_filter``); no size filter unless ``min_box_side`` > 0.

Sequences from ``speed_<k>x`` folders are named ``<seq>_speed_<k>x`` when the input holds several speeds (RVT has
no speed level); pass a single ``speed_<k>x`` folder to keep plain names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import hdf5plugin
import numpy as np

from chronofuse.datasets.simbench import find_sequences
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_directory
from chronofuse.io import BBOX_DTYPE, EventsReader, load_labels
from chronofuse.representations import COUNT_CUTOFF, NBINS, stacked_histogram

DT_MS = 50
REPR_NAME = f"stacked_histogram_dt={DT_MS}_nbins={NBINS}"
SPLITS = ("train", "val", "test")
#: RVT's jitter tolerance when matching label times to the frame grid (µs)
JITTER_US = 2000


def rvt_timestamps(label_t: np.ndarray, dt_us: int = DT_MS * 1000, label_period_us: int = DT_MS * 1000,
                   align_us: int = DT_MS * 1000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RVT's frame / representation timestamps from sorted label times (µs).

    Returns ``(frame_t, repr_t, frame_to_repr)``: label frame times, representation end times, and for each frame
    the index of the representation ending at it. `label_period_us` must be a positive multiple of `dt_us`.
    """
    if label_period_us <= 0 or label_period_us % dt_us:
        raise InputError(f"label period {label_period_us} µs must be a positive multiple of dt={dt_us} µs")
    uniq = np.unique(np.asarray(label_t, dtype=np.int64))
    uniq = uniq[uniq >= align_us]
    if uniq.size == 0:
        raise InputError(f"no label times at or after {align_us} µs")
    frames = [int(uniq[0])]
    n_between: list[int] = []
    for ts in uniq[1:].tolist():
        diff = ts - frames[-1]
        count = round(diff / label_period_us)
        if count > 0 and abs(diff - count * label_period_us) <= JITTER_US:
            frames.append(ts)
            n_between.append(count * (label_period_us // dt_us))
    frame_t = np.asarray(frames, dtype=np.int64)
    # representations before the first frame: every dt back from it, dropping a first window that reaches t < 0
    reprs = list(reversed(range(frames[0], 0, -dt_us)))[1:-1]
    for i, n in enumerate(n_between):
        edges = np.linspace(frames[i], frames[i + 1], n + 1).astype(np.int64).tolist()
        reprs.extend(edges[:-1])
    reprs.append(frames[-1])
    repr_t = np.asarray(reprs, dtype=np.int64)
    f2r = np.searchsorted(repr_t, frame_t, side="left").astype(np.int64)
    assert np.array_equal(repr_t[f2r], frame_t)
    return frame_t, repr_t, f2r


def _canonical(parts: list[np.ndarray]) -> np.ndarray:
    """Concatenate into a zero-initialised BBOX_DTYPE array (padding bytes zero: same input → same bytes)."""
    n = sum(int(p.size) for p in parts)
    out = np.zeros(n, BBOX_DTYPE)
    if n:
        cat = np.concatenate(parts)
        for name in BBOX_DTYPE.names:
            out[name] = cat[name]
    return out


def crop_to_fov(boxes: np.ndarray, height: int, width: int, min_box_side: float = 0.0) -> np.ndarray:
    """RVT's ``crop_to_fov_filter`` (clip corners to [0, W−1]×[0, H−1], drop empty boxes), then a side filter."""
    b = boxes.copy()
    x0 = np.clip(b["x"], 0, width - 1)
    y0 = np.clip(b["y"], 0, height - 1)
    x1 = np.clip(b["x"] + b["w"], 0, width - 1)
    y1 = np.clip(b["y"] + b["h"], 0, height - 1)
    b["x"], b["y"], b["w"], b["h"] = x0, y0, x1 - x0, y1 - y0
    keep = (b["w"] > 0) & (b["h"] > 0)
    if min_box_side > 0:
        keep &= (b["w"] >= min_box_side) & (b["h"] >= min_box_side)
    return b[keep]


def export_sequence(seq_dir: Path, out_seq: Path, label_period_ms: int = DT_MS, min_box_side: float = 0.0
                    ) -> dict[str, Any] | None:
    """Export one sequence folder; returns a summary, or None when no labels survive (RVT skips those)."""
    seq_dir, out_seq = Path(seq_dir), Path(out_seq)
    labels = load_labels(seq_dir / "labels.npy")
    with EventsReader(seq_dir / "events.h5") as r:
        h, w = r.height, r.width
        labels = crop_to_fov(labels, h, w, min_box_side)
        if labels.size == 0:
            return None
        frame_t, repr_t, f2r = rvt_timestamps(labels["t"], label_period_us=int(label_period_ms) * 1000)
        with atomic_directory(out_seq, "rvt") as tmp:
            ev_dir = tmp / "event_representations_v2" / REPR_NAME
            lab_dir = tmp / "labels_v2"
            ev_dir.mkdir(parents=True)
            lab_dir.mkdir(parents=True)
            lo = np.searchsorted(labels["t"], frame_t, side="left")
            hi = np.searchsorted(labels["t"], frame_t, side="right")
            per_frame = [labels[a:b] for a, b in zip(lo, hi)]
            lab = _canonical(per_frame)
            idx = np.cumsum([0] + [len(x) for x in per_frame[:-1]]).astype(np.int64)
            np.savez(lab_dir / "labels.npz", labels=lab, objframe_idx_2_label_idx=idx)
            np.save(lab_dir / "timestamps_us.npy", frame_t)
            np.save(ev_dir / "objframe_idx_2_repr_idx.npy", f2r)
            np.save(ev_dir / "timestamps_us.npy", repr_t)
            blosc = hdf5plugin.Blosc(cname="zstd", clevel=1, shuffle=hdf5plugin.Blosc.SHUFFLE)
            shape = (2 * NBINS, h, w)
            with h5py.File(ev_dir / "event_representations.h5", "w") as f:
                ds = f.create_dataset("data", shape=(len(repr_t),) + shape, dtype=np.uint8, chunks=(1,) + shape,
                                      **blosc)
                for i, t_end in enumerate(repr_t.tolist()):
                    ev = r.read(t_end - DT_MS * 1000, t_end + 1)  # T - dt <= t <= T
                    ds[i] = stacked_histogram(ev, h, w, nbins=NBINS, count_cutoff=COUNT_CUTOFF)
    return {"representations": int(repr_t.size), "label_frames": int(frame_t.size), "boxes": int(lab.size)}


def _split_and_name(seq: Path, root: Path, multi_speed: bool) -> tuple[str, str]:
    parts = seq.relative_to(root).parts if seq != root else (seq.name,)
    split = next((p for p in reversed(parts[:-1]) if p in SPLITS), None)
    if split is None:
        split = next((p for p in reversed(seq.parts) if p in SPLITS), "test")
    speed = next((p for p in parts if p.startswith("speed_") and p.endswith("x")), None)
    name = f"{seq.name}_{speed}" if (multi_speed and speed) else seq.name
    return split, name


def export_rvt(inp: str | Path, out: str | Path, label_period_ms: int = DT_MS,
               min_box_side: float = 0.0) -> dict[str, Any]:
    """Export every sequence under `inp` into RVT's layout under `out`. Returns counts."""
    inp, out = Path(inp), Path(out)
    if not inp.exists():
        raise InputError(f"{inp}: not found")
    seqs = find_sequences(inp, require=True)
    speeds = {p for s in seqs for p in s.relative_to(inp).parts if p.startswith("speed_") and p.endswith("x")}
    targets = []
    for s in seqs:
        split, name = _split_and_name(s, inp, len(speeds) > 1)
        targets.append((s, out / split / name))
    if len({t for _, t in targets}) != len(targets):
        raise InputError(f"{inp}: sequence names collide in RVT's <split>/<seq> layout")
    for _, t in targets:
        if t.exists():
            raise InputError(f"{t}: already exists; choose another OUT")
    summary = {"sequences": 0, "skipped_no_labels": 0, "representations": 0, "boxes": 0}
    for s, t in targets:
        t.parent.mkdir(parents=True, exist_ok=True)
        r = export_sequence(s, t, label_period_ms, min_box_side)
        if r is None:
            summary["skipped_no_labels"] += 1
            continue
        summary["sequences"] += 1
        summary["representations"] += r["representations"]
        summary["boxes"] += r["boxes"]
    for split in SPLITS:
        (out / split).mkdir(parents=True, exist_ok=True)
    return summary


__all__ = ["export_rvt", "export_sequence", "rvt_timestamps", "crop_to_fov", "REPR_NAME"]
