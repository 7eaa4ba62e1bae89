"""`simbench export --format rvt`: RVT's preprocessed layout; histograms equal a direct recomputation."""

from __future__ import annotations

import h5py
import hdf5plugin  # noqa: F401
import numpy as np
import pytest

from chronofuse.io import BBOX_DTYPE
from simbench.cli import main
from simbench.export_rvt import REPR_NAME, crop_to_fov, export_rvt, rvt_timestamps


def direct_histogram(ev: np.ndarray, t_end: int, dt: int, h: int, w: int) -> np.ndarray:
    """Independent recomputation: events with t_end-dt <= t <= t_end, RVT bins, clipped counts."""
    sel = ev[(ev["t"] >= t_end - dt) & (ev["t"] <= t_end)]
    out = np.zeros((20, h, w), np.int64)
    if sel.size:
        t0, t1 = int(sel["t"][0]), int(sel["t"][-1])
        for e in sel:
            b = min((10 * (int(e["t"]) - t0)) // max(t1 - t0, 1), 9)
            out[int(e["p"]) * 10 + b, int(e["y"]), int(e["x"])] += 1
    return np.minimum(out, 10).astype(np.uint8)


def test_rvt_timestamps_60hz():
    lt = np.rint(np.arange(0, 1_000_000, 1e6 / 60)).astype(np.int64)
    frames, reprs, f2r = rvt_timestamps(lt)
    assert frames[0] == 50_000 and np.all(np.diff(frames) == 50_000)
    assert np.array_equal(reprs[f2r], frames)
    assert np.all(np.diff(reprs) == 50_000)
    # 100 ms label period: 2 representations per label frame
    frames, reprs, f2r = rvt_timestamps(lt, label_period_us=100_000, align_us=100_000)
    assert frames[0] == 100_000 and np.all(np.diff(frames) == 100_000)
    # RVT drops the earliest representation before the first frame (range(f0, 0, -dt)[1:-1])
    assert reprs[0] == 100_000 and np.all(np.diff(reprs) == 50_000) and np.array_equal(reprs[f2r], frames)


def test_crop_to_fov():
    b = np.zeros(3, BBOX_DTYPE)
    b["x"], b["y"], b["w"], b["h"] = [-3, 60, 100], [2, 40, 5], [6, 10, 4], [4, 20, 4]
    c = crop_to_fov(b, 48, 64)
    assert c.size == 2  # the third lies entirely outside
    assert c["x"][0] == 0 and c["w"][0] == 3
    assert c["x"][1] == 60 and c["w"][1] == 3 and c["h"][1] == 7


def test_export_round_trip(tmp_path, tiny_sequence, capsys):
    root = tmp_path / "ds"
    ev, lab = tiny_sequence(root / "speed_1x" / "train" / "seq_0000", seed=5, n_events=4000,
                            duration_us=600_000, label_hz=60.0)
    tiny_sequence(root / "speed_1x" / "val" / "seq_0001", seed=6, n_events=500, duration_us=300_000)
    out = tmp_path / "rvt"
    assert main(["export", str(root), str(out), "--format", "rvt"]) == 0
    capsys.readouterr()
    seq = out / "train" / "seq_0000"
    rdir = seq / "event_representations_v2" / REPR_NAME
    with h5py.File(rdir / "event_representations.h5") as f:
        data = f["data"][()]
        assert f["data"].chunks == (1, 20, 48, 64)
    reprs = np.load(rdir / "timestamps_us.npy")
    f2r = np.load(rdir / "objframe_idx_2_repr_idx.npy")
    frames = np.load(seq / "labels_v2" / "timestamps_us.npy")
    npz = np.load(seq / "labels_v2" / "labels.npz")
    assert data.dtype == np.uint8 and data.shape == (reprs.size, 20, 48, 64)
    assert reprs.dtype == np.int64 and np.all(np.diff(reprs) == 50_000)
    assert np.array_equal(reprs[f2r], frames)
    assert np.array_equal(frames, lab["t"][(lab["t"] >= 50_000) & (lab["t"] % 50_000 == 0)].astype(np.int64)[::2])
    labels, idx = npz["labels"], npz["objframe_idx_2_label_idx"]
    assert labels.dtype == BBOX_DTYPE and idx.size == frames.size and idx[0] == 0
    for i, t in enumerate(frames):
        end = idx[i + 1] if i + 1 < idx.size else labels.size
        assert np.all(labels["t"][idx[i]:end] == t) and end - idx[i] == 2
    assert data.sum() > 0
    for i, t in enumerate(reprs):
        assert np.array_equal(data[i], direct_histogram(ev, int(t), 50_000, 48, 64)), i
    assert (out / "val" / "seq_0001").is_dir() and (out / "test").is_dir()
    # existing output -> refused
    assert main(["export", str(root), str(out), "--format", "rvt"]) == 2


def test_export_bad_input(tmp_path, tiny_sequence, capsys):
    assert main(["export", str(tmp_path / "none"), str(tmp_path / "o"), "--format", "rvt"]) == 2
    with pytest.raises(SystemExit) as e:
        main(["export", str(tmp_path), str(tmp_path / "o"), "--format", "nope"])
    assert e.value.code == 2
    tiny_sequence(tmp_path / "s", n_events=10)
    with pytest.raises(ValueError):
        export_rvt(tmp_path / "s", tmp_path / "o2", label_period_ms=70)
    capsys.readouterr()
