"""`simbench inspect` statistics (exact on a hand-made dataset) and `simbench preview` video output."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from chronofuse.io import BBOX_DTYPE
from simbench.cli import main
from simbench.inspect import dataset_summary, track_speeds


def test_track_speeds_exact():
    b = np.zeros(5, BBOX_DTYPE)
    b["t"] = [0, 0, 100_000, 100_000, 300_000]
    b["track_id"] = [1, 2, 1, 2, 1]
    b["x"] = [0, 10, 3, 10, 9]   # track 1: 3 px / 0.1 s, then 6 px / 0.2 s; track 2: (dx,dy)=(0,4) in 0.1 s
    b["y"] = [0, 0, 4, 4, 12]
    b["w"] = b["h"] = 5
    s = np.sort(track_speeds(b))
    assert np.allclose(s, sorted([50.0, 40.0, 50.0]))


def test_inspect_summary(tmp_path, tiny_sequence, capsys):
    root = tmp_path / "ds"
    tiny_sequence(root / "speed_1x" / "train" / "seq_0000", seed=1, n_events=3000, duration_us=1_000_000)
    tiny_sequence(root / "speed_1x" / "train" / "seq_0001", seed=2, n_events=1000, duration_us=1_000_000)
    tiny_sequence(root / "speed_2x" / "val" / "seq_0002", seed=3, n_events=500, duration_us=500_000)
    s = dataset_summary(root)
    assert list(s) == ["speed_1x/train", "speed_2x/val"]
    a = s["speed_1x/train"]
    assert a["sequences"] == 2 and a["duration_s"] == 2.0 and a["events_per_s"] == 2000.0
    assert a["boxes_per_class"] == {"drone": 40, "insect": 40}
    # track 1 moves at 30 px/s, track 2 at 10 px/s, equally often -> median 20, P90 30
    sp = a["object_speed_px_s"]
    assert sp["median"] == pytest.approx(20.0, rel=1e-4) and sp["p90"] == pytest.approx(30.0, rel=1e-4)
    assert s["speed_2x/val"]["events_per_s"] == 1000.0
    assert main(["inspect", str(root)]) == 0
    out = capsys.readouterr().out
    assert "speed_1x/train" in out and "drone=40" in out
    assert main(["inspect", str(tmp_path / "missing")]) == 2


def test_preview_writes_video(tmp_path, tiny_sequence, capsys):
    tiny_sequence(tmp_path / "seq", n_events=3000, duration_us=500_000)
    out = tmp_path / "p.mp4"
    assert main(["preview", str(tmp_path / "seq"), "--out", str(out), "--fps", "20"]) == 0
    cap = cv2.VideoCapture(str(out))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, frame = cap.read()
    cap.release()
    assert ok and n == 10 and frame.shape == (96, 128, 3)
    assert main(["preview", str(tmp_path / "nope"), "--out", str(out)]) == 2
    capsys.readouterr()


def test_box_side_and_shift_per_horizon(tmp_path, tiny_sequence, capsys):
    from simbench.inspect import shift_ratios
    b = np.zeros(4, BBOX_DTYPE)
    b["t"] = [0, 33333, 0, 66666]
    b["track_id"] = [1, 1, 2, 2]
    b["x"] = [0, 5, 0, 0]          # track 1: 5 px per 33.333 ms, side 10 -> 0.5; track 2: 8 px over 2Δ, side 20 -> 0.2
    b["y"] = [0, 0, 0, 8]
    b["w"] = [10, 10, 20, 20]
    b["h"] = [4, 4, 5, 5]
    assert np.allclose(np.sort(shift_ratios(b, 33333)), [0.2, 0.5])
    root = tmp_path / "ds"
    tiny_sequence(root / "speed_1x" / "train" / "seq_0000", seed=1, n_events=3000, duration_us=1_000_000)
    s = dataset_summary(root)["speed_1x/train"]
    from chronofuse.io import load_labels
    lab = load_labels(root / "speed_1x" / "train" / "seq_0000" / "labels.npy")
    side = np.maximum(lab["w"], lab["h"])
    assert s["box_side_px"]["samples"] == lab.size
    assert s["box_side_px"]["p10_p50_p90"][1] == pytest.approx(float(np.median(side)))
    assert s["shift_per_horizon"]["horizon_us"] == 33333 and s["shift_per_horizon"]["samples"] > 0
    assert main(["inspect", str(root), "--horizon-ms", "50"]) == 0
    assert "shift over 50 ms / side" in capsys.readouterr().out
    assert main(["inspect", str(root), "--horizon-ms", "0"]) == 2
