"""`simbench timewarp`: exact t' = floor(t/k) for events, labels and frames; layout mirrored; bad input."""

from __future__ import annotations

import json
from fractions import Fraction

import h5py
import hdf5plugin  # noqa: F401
import numpy as np
import pytest

from chronofuse.datasets import load_sequence
from chronofuse.errors import InputError
from chronofuse.io import EventsReader, load_labels, read_events
from simbench.cli import main
from simbench.timewarp import parse_factor, timewarp, warp_duration, warp_times


def test_warp_times_exact():
    t = np.array([0, 1, 2, 3, 4, 5, 299_999, 10**12], dtype=np.int64)
    assert warp_times(t, Fraction(2)).tolist() == [0, 0, 1, 1, 2, 2, 149_999, 5 * 10**11]
    # 1.5 = 3/2: floor(t * 2 / 3), exactly (no float rounding at multiples)
    assert warp_times(t, parse_factor("1.5")).tolist() == [int(v) * 2 // 3 for v in t]
    k = parse_factor("1.1")
    assert k == Fraction(11, 10)
    big = np.arange(10**9, 10**9 + 1000, dtype=np.int64)
    assert warp_times(big, k).tolist() == [int(v) * 10 // 11 for v in big]
    assert warp_duration(1_000_000, Fraction(3)) == 333_334  # ceil
    assert warp_duration(1_000_000, Fraction(2)) == 500_000


def test_timewarp_dataset_root(tmp_path, tiny_sequence):
    root = tmp_path / "ds"
    ev1, lab1 = tiny_sequence(root / "speed_1x" / "train" / "seq_0000", seed=1, frames=True)
    ev2, lab2 = tiny_sequence(root / "speed_1x" / "test" / "seq_0001", seed=2)
    (root / "dataset.json").write_text(json.dumps({"format": "simbench", "config": {"seed": 0}}))
    out = tmp_path / "warped"
    res = timewarp(root, out, "2.5")
    assert res["sequences"] == 2 and res["events"] == ev1.size + ev2.size
    for rel, ev, lab in (("speed_1x/train/seq_0000", ev1, lab1), ("speed_1x/test/seq_0001", ev2, lab2)):
        d = out / rel
        got = read_events(d / "events.h5")
        assert np.array_equal(got["t"], (ev["t"] * 2) // 5)
        for f in ("x", "y", "p"):
            assert np.array_equal(got[f], ev[f])
        gl = load_labels(d / "labels.npy")
        assert np.array_equal(gl["t"], (lab["t"] * 2) // 5)
        for f in ("x", "y", "w", "h", "class_id", "track_id"):
            assert np.array_equal(gl[f], lab[f])
        meta = json.loads((d / "meta.json").read_text())
        assert meta["duration_us"] == 400_000 and meta["timewarp"]["speed"] == 2.5
        assert meta["effective_speed"] == 2.5 and meta["label_hz"] == 50.0
        with EventsReader(d / "events.h5") as r:  # ms_to_idx rebuilt for the new times
            ms = r.ms_to_idx
            t = got["t"]
            assert ms.size == 401
            for m in (0, 17, 200, 399):
                i = int(ms[m])
                assert (i == t.size or t[i] >= m * 1000) and (i == 0 or t[i - 1] < m * 1000)
        seq = load_sequence(d)
        assert seq.duration_us == 400_000
        w = seq.read_events(100_000, 200_000)
        assert np.array_equal(w["t"], got["t"][(got["t"] >= 100_000) & (got["t"] < 200_000)])
        seq.close()
    with h5py.File(out / "speed_1x/train/seq_0000/frames.h5") as f, \
            h5py.File(root / "speed_1x/train/seq_0000/frames.h5") as g:
        assert np.array_equal(f["t"][()], (g["t"][()] * 2) // 5)
        assert np.array_equal(f["frames"][()], g["frames"][()])
    assert json.loads((out / "dataset.json").read_text())["timewarp"]["speed"] == 2.5


def test_timewarp_single_sequence_cli(tmp_path, tiny_sequence, capsys):
    ev, lab = tiny_sequence(tmp_path / "seq", seed=3)
    assert main(["timewarp", str(tmp_path / "seq"), str(tmp_path / "out"), "--speed", "4"]) == 0
    got = read_events(tmp_path / "out" / "events.h5")
    assert np.array_equal(got["t"], ev["t"] // 4)
    # output exists -> refuse, nothing overwritten
    before = (tmp_path / "out" / "events.h5").read_bytes()
    assert main(["timewarp", str(tmp_path / "seq"), str(tmp_path / "out"), "--speed", "2"]) == 2
    assert (tmp_path / "out" / "events.h5").read_bytes() == before
    capsys.readouterr()


@pytest.mark.parametrize("k", ["0", "-1", "abc", "nan"])
def test_timewarp_bad_speed(tmp_path, tiny_sequence, k, capsys):
    tiny_sequence(tmp_path / "seq", n_events=10)
    assert main(["timewarp", str(tmp_path / "seq"), str(tmp_path / "out"), "--speed", k]) == 2
    assert not (tmp_path / "out").exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "speed" in err[0]


def test_timewarp_missing_input(tmp_path):
    with pytest.raises(InputError):
        timewarp(tmp_path / "nope", tmp_path / "out", 2)
