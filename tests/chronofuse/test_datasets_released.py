"""The real datasets as released: each test writes the layout its source publishes (tests/helpers/released_layouts.py
names the sources) and holds the loader to it.

1 RVT's ds2 Gen4 files + label scaling · 2 Gen4 time clamp · 3 filter presets · 4 FRED's Prophesee HDF5 (ECF) ·
5 FRED's Metavision clock · 6 FRED's split files · 7 EV-Flying N×6 arrays · 8 optional decoders · the check report
and its one-line errors on broken layouts.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import h5py
import hdf5plugin
import numpy as np
import pytest

from chronofuse.cli import main as cli_main
from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.errors import InputError
from chronofuse.io import EVENT_DTYPE

from paths import REPO
from released_layouts import ECF_FIXTURE, ecf_fixture_events, encode_evt3, evflying_array, write_tmp_index

H, W = 720, 1280
#: the box dtype of the Gen4 release and of RVT's labels.npz (prophesee-automotive-dataset-toolbox box_loading.py)
GEN4_BOX_DTYPE = np.dtype([("t", "<u8"), ("x", "<f4"), ("y", "<f4"), ("w", "<f4"), ("h", "<f4"), ("class_id", "u1"),
                           ("class_confidence", "<f4"), ("track_id", "<u4")])


#: FRED's decoders are the `fred` extra (installed by `make setup`); without it these tests skip
needs_evlib = pytest.mark.skipif(importlib.util.find_spec("evlib") is None, reason="pip install '.[fred]'")
needs_evt3 = pytest.mark.skipif(importlib.util.find_spec("evt3") is None, reason="pip install '.[fred]'")


@pytest.fixture(autouse=True)
def _cache_in_tmp(tmp_path, monkeypatch):
    monkeypatch.setenv("CHRONOFUSE_CACHE_DIR", str(tmp_path / "_cache"))


def events(t, seed=0, width=W, height=H) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.zeros(len(t), EVENT_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = t, rng.integers(0, width, len(t)), rng.integers(0, height, len(t)), \
        rng.integers(0, 2, len(t))
    return ev


def check_cli(capsys, *args) -> tuple[int, str, list[str]]:
    rc = cli_main(["datasets", "check", *map(str, args)])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err.strip().splitlines()


# ---------------------------------------------------------------------------------------------------------------
# 1. RVT preprocessed Gen4: event_representations_ds2_nearest.h5 at 640×360, labels at 1280×720
def write_rvt_gen4(seq: Path, names=("event_representations_ds2_nearest.h5",), h=36, w=64) -> np.ndarray:
    """RVT's preprocess_dataset.py output for one gen4 sequence (small frames; the factor is in the file name)."""
    rdir, ldir = seq / "event_representations_v2" / "stacked_histogram_dt=50_nbins=10", seq / "labels_v2"
    rdir.mkdir(parents=True)
    ldir.mkdir(parents=True)
    repr_t = np.arange(1, 21, dtype=np.int64) * 50_000  # 50 ms steps up to 1 s
    for name in names:
        with h5py.File(rdir / name, "w") as f:
            f.create_dataset("data", data=np.ones((20, 20, h, w), np.uint8), chunks=(1, 20, h, w),
                             **hdf5plugin.Blosc(cname="zstd"))
    np.save(rdir / "timestamps_us.npy", repr_t)
    frame_t = np.array([300_000, 600_000, 900_000], np.int64)
    np.save(rdir / "objframe_idx_2_repr_idx.npy", np.searchsorted(repr_t, frame_t))
    lab = np.zeros(5, GEN4_BOX_DTYPE)  # full-resolution boxes (crop_to_fov at 1280×720)
    lab["t"] = [300_000, 600_000, 600_000, 900_000, 900_000]
    lab["x"], lab["y"] = [100, 200, 1000, 40, 640], [50, 60, 500, 20, 360]
    lab["w"], lab["h"] = [40, 24, 44, 200, 18], [40, 24, 44, 100, 80]
    lab["class_id"], lab["class_confidence"], lab["track_id"] = [2, 0, 1, 2, 0], 1, np.arange(5)
    np.savez(ldir / "labels.npz", labels=lab, objframe_idx_2_label_idx=np.array([0, 1, 3]))
    np.save(ldir / "timestamps_us.npy", frame_t)
    return lab


def test_rvt_gen4_ds2_labels_scaled_to_the_histograms(tmp_path):
    lab = write_rvt_gen4(tmp_path / "test" / "moorea_2019-02-19_004_td_1159500000_1219500000")
    (seq_dir,) = find_sequences(tmp_path, format="rvt")
    with load_sequence(seq_dir, format="rvt") as seq:
        assert (seq.height, seq.width) == (36, 64) and seq.meta["downsample_factor"] == 2
        assert seq.meta["representation_file"] == "event_representations_ds2_nearest.h5"
        assert (seq.meta["original_height"], seq.meta["original_width"]) == (72, 128)
        for k in ("x", "y", "w", "h"):
            np.testing.assert_allclose(seq.labels[k], lab[k] / 2)  # RVT: ObjectLabelFactory(downsample_factor=2)
        np.testing.assert_array_equal(seq.labels["t"], lab["t"])
        assert seq.meta["eval_filter"]["min_box_diag"] == 30 and seq.meta["eval_filter"]["min_box_side"] == 10
        assert seq.read_histograms(0, 2).shape == (2, 20, 36, 64)
    # both files present: ds2 is RVT's Gen4 setting; downsampled=False reads the full-resolution one, unscaled
    shutil.rmtree(tmp_path / "test")
    write_rvt_gen4(tmp_path / "q", names=("event_representations.h5", "event_representations_ds2_nearest.h5"))
    with load_sequence(tmp_path / "q", format="rvt") as seq:
        assert seq.meta["downsample_factor"] == 2
    with load_sequence(tmp_path / "q", format="rvt", downsampled=False) as seq:
        assert seq.meta["downsample_factor"] == 1
        np.testing.assert_allclose(seq.labels["w"], lab["w"])


def test_rvt_gen4_filters_scale_with_the_representation(tmp_path):
    lab = write_rvt_gen4(tmp_path / "s")
    with load_sequence(tmp_path / "s", format="rvt", filters="rvt-gen4") as seq:
        # at ds2: t > 0.5 s, diagonal >= 30, side >= 10 (RVT evaluation.py halves 60/20): box 0 is too early,
        # box 1 (12×12) too small, box 4 (9 px wide) too thin
        np.testing.assert_array_equal(seq.labels["track_id"], [2, 3])
        np.testing.assert_array_equal(seq.objframe_idx_2_label_idx, [0, 0, 1])  # frames follow the kept boxes
        assert seq.frame_labels(0).size == 0 and seq.frame_labels(1)["track_id"].tolist() == [2]
        assert seq.frame_labels(2)["track_id"].tolist() == [3]
    full = lab.copy()
    with load_sequence(tmp_path / "s", format="rvt", filters="psee-toolbox") as seq:  # 0.1 s, 60/10 at full res
        keep = (full["t"] > 100_000) & (full["w"] ** 2 + full["h"] ** 2 >= 3600) & (full["w"] >= 10) & (full["h"] >= 10)
        np.testing.assert_array_equal(seq.labels["track_id"], full["track_id"][keep])


def test_rvt_truncated_h5_is_one_line(tmp_path, capsys):
    write_rvt_gen4(tmp_path / "test" / "s")
    h5 = tmp_path / "test" / "s" / "event_representations_v2" / "stacked_histogram_dt=50_nbins=10" / \
        "event_representations_ds2_nearest.h5"
    h5.write_bytes(h5.read_bytes()[:3000])
    rc, _, err = check_cli(capsys, tmp_path, "--format", "rvt")
    assert rc == 2 and len(err) == 1 and "cannot open as HDF5 (truncated or corrupt?)" in err[0]


# ---------------------------------------------------------------------------------------------------------------
# 2. Gen4 _td.h5 times that go back: RVT's running-maximum clamp, counted; strict on request
def rvt_correct_time(t: np.ndarray) -> np.ndarray:
    """preprocess_dataset.py H5Reader._correct_time, verbatim in Python."""
    t = t.copy()
    time_last = 0
    for idx, time in enumerate(t):
        if time < time_last:
            t[idx] = time_last
        else:
            time_last = time
    return t


def write_gen4_td_h5(folder: Path, stem: str, ev: np.ndarray, boxes: np.ndarray | None = None) -> None:
    """A 1 Mpx release sequence in h5 form: <stem>_td.h5 with /events/{t,x,y,p} and <stem>_bbox.npy."""
    folder.mkdir(parents=True, exist_ok=True)
    with h5py.File(folder / f"{stem}_td.h5", "w") as f:
        g = f.create_group("events")
        for k in "txyp":
            g.create_dataset(k, data=ev[k], chunks=True, **hdf5plugin.Blosc())
        g.create_dataset("height", data=H)
        g.create_dataset("width", data=W)
    if boxes is None:
        boxes = np.zeros(2, GEN4_BOX_DTYPE)
        boxes["t"], boxes["x"], boxes["y"], boxes["w"], boxes["h"], boxes["class_id"] = [600_000, 700_000], 10, 10, \
            80, 80, 2
    np.save(folder / f"{stem}_bbox.npy", boxes)


def test_gen4_td_h5_times_clamped_like_rvt(tmp_path, capsys):
    rng = np.random.default_rng(3)
    t = np.sort(rng.integers(0, 2_000_000, 30_000))
    back = rng.choice(t.size - 1, 40, replace=False) + 1
    t[back] -= rng.integers(1, 3000, back.size)  # times that go back, as in the release
    ev = events(t, seed=4)
    write_gen4_td_h5(tmp_path / "test", "moorea_2019-06-17_test_02_000_976500000_1036500000", ev)
    want = ev.copy()
    want["t"] = rvt_correct_time(ev["t"])
    n_fixed = int(np.count_nonzero(want["t"] != ev["t"]))
    assert n_fixed > 0
    (path,) = find_sequences(tmp_path, format="gen4")
    with load_sequence(path, format="gen4", keep_classes=None) as seq:
        assert seq.meta["time_regressions"] == n_fixed and seq.meta["time_order"] == "clamp"
        got = seq.read_index(0, seq.num_events)
        np.testing.assert_array_equal(got["t"], want["t"])
        for t0, t1 in [(0, 1), (0, 333_333), (333_333, 1_500_001), (1_999_000, 10**9)]:
            m = (want["t"] >= t0) & (want["t"] < t1)
            np.testing.assert_array_equal(seq.read_events(t0, t1)["t"], want["t"][m])
            np.testing.assert_array_equal(seq.read_events(t0, t1)["x"], want["x"][m])
    assert len(list((tmp_path / "_cache").glob("gen4-time-*.npz"))) == 1  # scanned once, then cached
    with load_sequence(path, format="gen4", time_order="as-is") as seq:
        assert seq.meta["time_regressions"] is None
        np.testing.assert_array_equal(seq.read_index(0, seq.num_events)["t"], ev["t"])
    with pytest.raises(InputError, match=r"event time goes back at event \d+ .*time_order='clamp'"):
        load_sequence(path, format="gen4", time_order="strict")
    rc, out, _ = check_cli(capsys, tmp_path, "--format", "gen4")
    assert rc == 0 and f"time clamped   {n_fixed} events" in out and "were clamped to the running maximum" in out
    rc, _, err = check_cli(capsys, tmp_path, "--format", "gen4", "--strict-time")
    assert rc == 2 and len(err) == 1 and "event time goes back" in err[0]


# ---------------------------------------------------------------------------------------------------------------
# 3. evaluation filter presets
def test_filter_presets_match_the_published_scripts(tmp_path, capsys):
    b = np.zeros(8, GEN4_BOX_DTYPE)  # boundary boxes: t at the skip times, side 20 / 10, diagonal exactly 60
    b["t"] = [100_000, 100_001, 500_000, 500_001, 600_000, 600_000, 600_000, 600_000]
    b["w"], b["h"] = [60, 60, 60, 60, 20, 12, 36, 9], [60, 60, 60, 60, 60, 60, 48, 90]
    b["x"] = b["y"] = 10
    b["class_id"] = 2
    ev = events(np.arange(0, 700_000, 50), seed=1)
    write_gen4_td_h5(tmp_path / "g", "s", ev, b)

    def toolbox_filter_boxes(boxes, skip_ts, min_box_diag, min_box_side):  # src/io/box_filtering.py
        ts, width, height = boxes["t"], boxes["w"], boxes["h"]
        mask = (ts > skip_ts) * (width ** 2 + height ** 2 >= min_box_diag ** 2) * (width >= min_box_side) * \
            (height >= min_box_side)
        return boxes[mask]

    cases = {"rvt-gen4": (500_000, 60, 20), "psee-toolbox": (100_000, 60, 10)}  # evaluation.py; psee_evaluator.py
    for name, args in cases.items():
        with load_sequence(tmp_path / "g" / "s_td.h5", format="gen4", filters=name) as seq:
            np.testing.assert_array_equal(seq.labels["t"], toolbox_filter_boxes(b, *args)["t"])
            assert seq.meta["filters"] == name
        with load_sequence(tmp_path / "g" / "s_td.h5", format="gen4", filters=name, downsample=True) as seq:
            half = b.copy()
            for k in "xywh":
                half[k] = b[k] / 2
            want = toolbox_filter_boxes(half, args[0], args[1] / 2, args[2] / 2)
            np.testing.assert_array_equal(seq.labels["w"], want["w"])
    with load_sequence(tmp_path / "g" / "s_td.h5", format="gen4", filters="none") as seq:
        assert seq.labels.size == b.size
    with pytest.raises(InputError, match="unknown box filter preset 'rvt'"):
        load_sequence(tmp_path / "g" / "s_td.h5", format="gen4", filters="rvt")
    rc, out, _ = check_cli(capsys, tmp_path / "g", "--format", "gen4", "--filters", "psee-toolbox")
    assert rc == 0 and "filters        psee-toolbox" in out and "boxes          6 " in out
    rc, _, err = check_cli(capsys, tmp_path / "g", "--format", "fred", "--filters", "rvt-gen4")
    assert rc == 2 and err == ["chronofuse datasets: error: --filters applies to --format gen4/rvt only"]


# ---------------------------------------------------------------------------------------------------------------
# 4. FRED's release: {train,test}/<id>/Event/events.hdf5 (Prophesee HDF5, ECF) + coordinates.txt with id and model
FRED_COORDS = "".join(f"{k / 30:.6f}: {100 + k}, 200, {140 + k}, 230, 1, DJI Mini 2\n" for k in range(8))


def write_fred_release(root: Path, split: str, seq_id: str, nested: bool = False,
                       shift_attr: int | None = None) -> Path:
    seq = root / split / seq_id / (seq_id if nested else "")
    (seq / "Event" / "Frames").mkdir(parents=True)
    shutil.copyfile(ECF_FIXTURE, seq / "Event" / "events.hdf5")
    if shift_attr is not None:
        with h5py.File(seq / "Event" / "events.hdf5", "a") as f:
            f.attrs.create("time_shift", str(shift_attr), dtype=h5py.string_dtype())
    (seq / "coordinates.txt").write_text(FRED_COORDS)
    return seq


@needs_evlib
def test_fred_prophesee_hdf5_ecf(tmp_path):
    ref = ecf_fixture_events()
    seq_dir = write_fred_release(tmp_path / "FRED", "train", "36", nested=True)  # zips unpack to train/36/36/
    assert find_sequences(tmp_path / "FRED", format="fred") == [seq_dir]
    with load_sequence(seq_dir, format="fred") as seq:
        assert seq.meta["source"] == "prophesee-hdf5" and (seq.height, seq.width) == (H, W)
        assert seq.meta["time_offset_us"] == 0 and seq.meta["time_shift_source"] == "none"
        got = seq.read_index(0, seq.num_events)
        assert got.size == ref.size == 20254  # two ECF chunks, the second partial
        np.testing.assert_array_equal(got["t"], ref["t"])
        np.testing.assert_array_equal(got["x"], ref["x"])
        np.testing.assert_array_equal(got["y"], ref["y"])
        np.testing.assert_array_equal(got["p"], ref["p"])
        m = (ref["t"] >= 100_000) & (ref["t"] < 133_333)
        np.testing.assert_array_equal(seq.read_events(100_000, 133_333)["x"], ref["x"][m])
        np.testing.assert_array_equal(seq.labels["t"], np.rint(np.arange(8) / 30 * 1e6))
        assert seq.meta["models"] == {"DJI Mini 2": 8}
    cached = list((tmp_path / "_cache").glob("*.events.h5"))
    assert len(cached) == 1
    # the SDK's time_shift attribute (files recorded to HDF5 directly) is subtracted; raw keeps the stored times
    seq_dir = write_fred_release(tmp_path / "F2", "test", "7", shift_attr=900)
    with load_sequence(seq_dir, format="fred") as seq:
        assert seq.meta["time_shift_source"] == "hdf5_time_shift"
        np.testing.assert_array_equal(seq.read_index(0, 5)["t"], ref["t"][:5] - 900)
    with load_sequence(seq_dir, format="fred", time_origin="raw") as seq:
        np.testing.assert_array_equal(seq.read_index(0, 5)["t"], ref["t"][:5])


@needs_evlib
def test_fred_hdf5_corrupt_chunk_and_truncation(tmp_path):
    seq_dir = write_fred_release(tmp_path / "FRED", "train", "1")
    h5 = seq_dir / "Event" / "events.hdf5"
    with h5py.File(h5, "r") as f:
        info = f["CD/events"].id.get_chunk_info(0)
    data = bytearray(h5.read_bytes())
    data[info.byte_offset:info.byte_offset + 4] = (100 << 2).to_bytes(4, "little")  # header: 100 events, not 16384
    h5.write_bytes(bytes(data))
    with pytest.raises(InputError, match="ECF chunk at event 0 holds 100 events, the dataset says 16384"):
        load_sequence(seq_dir, format="fred")
    h5.write_bytes(ECF_FIXTURE.read_bytes()[:20_000])
    with pytest.raises(InputError, match="truncated or corrupt|corrupt or truncated"):
        load_sequence(seq_dir, format="fred")
    assert not list((tmp_path / "_cache").glob("*.events.h5"))  # nothing half-decoded is cached


# ---------------------------------------------------------------------------------------------------------------
# 5. FRED's clock: the Metavision SDK's timestamp shift (index file, else the first TIME_HIGH)
def raw_sequence(folder: Path, time_high_from: int, n: int = 4000, span_us: int = 6_000_000, seed: int = 5):
    """A Drive-mirror sequence: Event/events.raw (EVT 3.0) starting at TIME_HIGH `time_high_from`, boxes at
    0..0.2 s on the frame clock. Returns the absolute (unshifted) event times' array."""
    base = time_high_from << 12
    ev = events(base + np.sort(np.random.default_rng(seed).integers(0, span_us, n)), seed=seed)
    (folder / "Event").mkdir(parents=True)
    (folder / "Event" / "events.raw").write_bytes(encode_evt3(ev["t"], ev["x"], ev["y"], ev["p"],
                                                              time_high_from=time_high_from))
    (folder / "coordinates.txt").write_text("".join(f"{k / 30:.6f}: 10, 20, 50, 60\n" for k in range(7)))
    return ev


@needs_evt3
def test_fred_raw_clock_shift_from_first_time_high(tmp_path, capsys):
    ev = raw_sequence(tmp_path / "FRED" / "0", time_high_from=3000)  # 12.3 s into the sensor clock; wraps 2^24 µs
    shift = (3000 - 1) << 12  # openeb evt3_decoder.h: t = time_high; if (t > 0) --t; shift = t << 12
    with load_sequence(tmp_path / "FRED" / "0", format="fred") as seq:
        assert seq.meta["time_origin"] == "metavision" and seq.meta["time_shift_source"] == "first_time_high"
        assert seq.meta["time_offset_us"] == shift
        got = seq.read_index(0, seq.num_events)
        np.testing.assert_array_equal(got["t"], ev["t"] - shift)
        assert 4096 <= got["t"][0] < 8192 and int(ev["t"][-1]) > 1 << 24
        m = (ev["t"] - shift >= 0) & (ev["t"] - shift < 250_000)
        np.testing.assert_array_equal(seq.read_events(0, 250_000)["x"], ev["x"][m])
    with load_sequence(tmp_path / "FRED" / "0", format="fred", time_origin="raw") as seq:
        np.testing.assert_array_equal(seq.read_index(0, seq.num_events)["t"], ev["t"])
    # raw times put the boxes (0..0.2 s) 12 s before any event: check says so; the default clock does not
    rc, out, _ = check_cli(capsys, tmp_path / "FRED", "--format", "fred", "--time-origin", "raw")
    assert rc == 0 and "7 of 7 boxes lie in event-free time" in out
    rc, out, _ = check_cli(capsys, tmp_path / "FRED", "--format", "fred")
    assert rc == 0 and "0 in event-free time" in out and "warning" not in out


@needs_evt3
@pytest.mark.parametrize("th", [0, 1])
def test_fred_raw_clock_small_first_time_high(tmp_path, th):
    ev = raw_sequence(tmp_path / "s", time_high_from=th, span_us=200_000)
    with load_sequence(tmp_path / "s", format="fred") as seq:
        assert seq.meta["time_offset_us"] == 0  # max(th - 1, 0) << 12
        np.testing.assert_array_equal(seq.read_index(0, 10)["t"], ev["t"][:10])


@needs_evt3
def test_fred_raw_clock_from_tmp_index(tmp_path):
    ev = raw_sequence(tmp_path / "7", time_high_from=285)
    raw = tmp_path / "7" / "Event" / "events.raw"
    write_tmp_index(raw, 1_163_264)  # the value third-party FRED tools read for sequence 7 (285 - 1) * 4096
    with load_sequence(tmp_path / "7", format="fred") as seq:
        assert (seq.meta["time_shift_source"], seq.meta["time_offset_us"]) == ("tmp_index", 1_163_264)
        assert seq.meta["warnings"] == []
        np.testing.assert_array_equal(seq.read_index(0, 10)["t"], ev["t"][:10] - 1_163_264)
    write_tmp_index(raw, 1_000_000)  # an index that disagrees with the data: the SDK uses the index; we warn
    with load_sequence(tmp_path / "7", format="fred") as seq:
        assert seq.meta["time_offset_us"] == 1_000_000 and "the index is used" in seq.meta["warnings"][0]
    write_tmp_index(raw, 1_000_000, size=raw.stat().st_size + 1)  # stale index (other size): the SDK rebuilds it
    with load_sequence(tmp_path / "7", format="fred") as seq:
        assert (seq.meta["time_shift_source"], seq.meta["time_offset_us"]) == ("first_time_high", 1_163_264)
        assert "stale index" in seq.meta["warnings"][0]


# ---------------------------------------------------------------------------------------------------------------
# 6. FRED's split files: dataset_splits/canonical/{train,test}_split.txt, challenging/challenging_{train,test}_split.txt
def fred_tree(root: Path) -> dict[str, Path]:
    seqs = {}
    for split, ids in (("train", ("0", "3", "12")), ("test", ("5", "9"))):
        for i in ids:
            d = root / split / i
            (d / "Event" / "Frames").mkdir(parents=True)
            (d / "coordinates.txt").write_text("0.0: 1, 2, 30, 40, 1, DJI Tello EDU\n")
            seqs[i] = d
    splits = root / "dataset_splits"
    (splits / "canonical").mkdir(parents=True)
    (splits / "challenging").mkdir()
    (splits / "canonical" / "train_split.txt").write_text("0/\n3/\n12/\n")
    (splits / "canonical" / "test_split.txt").write_text("5/\n9/\n")
    (splits / "challenging" / "challenging_train_split.txt").write_text("0\n9\n")  # crosses the folders
    (splits / "challenging" / "challenging_test_split.txt").write_text("3\n5\n12\n")
    return seqs


def test_fred_released_split_files(tmp_path, capsys):
    s = fred_tree(tmp_path / "FRED")
    root = tmp_path / "FRED"
    assert find_sequences(root, format="fred", split="canonical_train") == [s["0"], s["3"], s["12"]]
    assert find_sequences(root, format="fred", split="canonical/test") == [s["5"], s["9"]]
    assert find_sequences(root, format="fred", split="challenging_train") == [s["0"], s["9"]]
    assert find_sequences(root, format="fred", split="challenging_test") == [s["3"], s["5"], s["12"]]
    assert find_sequences(root, format="fred", split="test") == [s["5"], s["9"]]  # the release's folders
    moved = tmp_path / "repo_splits"
    shutil.move(root / "dataset_splits", moved)
    assert find_sequences(root, format="fred", split="challenging_train", splits_dir=moved) == [s["0"], s["9"]]
    with pytest.raises(InputError, match=r"dataset_splits/challenging/challenging_test_split.txt: split file not"):
        find_sequences(root, format="fred", split="challenging_test")
    (moved / "canonical" / "test_split.txt").write_text("5/\n44/\n")
    with pytest.raises(InputError, match="sequence '44' not found"):
        find_sequences(root, format="fred", split="canonical_test", splits_dir=moved)
    (root / "test" / "44.zip").write_bytes(b"PK")
    with pytest.raises(InputError, match=r"sequence '44' not found .*\(test/44.zip is not unpacked\)"):
        find_sequences(root, format="fred", split="canonical_test", splits_dir=moved)
    with pytest.raises(InputError, match="split 'val' not found"):
        find_sequences(root, format="fred", split="val")


# ---------------------------------------------------------------------------------------------------------------
# 7. EV-Flying: {Train,Test}/<id>/<id>.npy float64 N×6 (x, y, p, t_us, id, class) + coordinates.txt + tracks.txt
EVF_COORDS = "1.33332: 490.0, 413.0, 539.0, 448.0, 1, 3\n6.33327: 609.0, 280.0, 651.0, 308.0, 2, 2\n"


def write_evflying_release(root: Path, split: str, seq_id: str, arr: np.ndarray) -> Path:
    d = root / split / seq_id
    d.mkdir(parents=True)
    np.save(d / f"{seq_id}.npy", arr)
    (d / "coordinates.txt").write_text(EVF_COORDS)
    (d / "tracks.txt").write_text("1.33332, 1, 490, 413, 49, 35\n")
    return d


def test_evflying_released_arrays_and_per_event_objects(tmp_path):
    arr = evflying_array(5000, 7_000_000, seed=8)
    d = write_evflying_release(tmp_path / "Ev-Flying", "Test", "24", arr)
    write_evflying_release(tmp_path / "Ev-Flying", "Train", "0", evflying_array(100, 10_000, seed=9))
    assert find_sequences(tmp_path / "Ev-Flying", format="evflying", split="test") == [d]  # Linux: Test/
    assert find_sequences(tmp_path / "Ev-Flying", format="evflying", split="TRAIN")[0].name == "0"
    with load_sequence(d, format="evflying") as seq:
        assert seq.meta["layout"] == "xypt-id-class" and seq.meta["per_event_labels"]
        ev = seq.read_index(0, seq.num_events)
        np.testing.assert_array_equal(ev["t"], arr[:, 3].astype(np.int64))
        np.testing.assert_array_equal(ev["x"], arr[:, 0])
        np.testing.assert_array_equal(ev["p"], arr[:, 2])
        obj = seq.read_index_objects(0, seq.num_events)
        np.testing.assert_array_equal(obj["track_id"], arr[:, 4])  # -1 = background
        cls = {0: -1, 1: 1, 2: 2, 3: 0}  # EV-Flying 0 background, 1 bird, 2 insect, 3 drone -> ours (-1, 1, 2, 0)
        np.testing.assert_array_equal(obj["class_id"], [cls[int(c)] for c in arr[:, 5]])
        t0, t1 = 2_000_000, 2_500_000
        win, wobj = seq.read_events(t0, t1), seq.read_event_objects(t0, t1)
        m = (arr[:, 3] >= t0) & (arr[:, 3] < t1)
        assert win.size == wobj.size == int(m.sum()) > 0
        np.testing.assert_array_equal(wobj["track_id"], arr[m, 4])
        np.testing.assert_array_equal(seq.labels["class_id"], [0, 2])  # 3 drone -> 0, 2 insect -> 2
        np.testing.assert_array_equal(seq.labels["t"], [1_333_320, 6_333_270])


def test_evflying_wrong_shape_and_missing_coordinates(tmp_path):
    d = write_evflying_release(tmp_path, "Train", "3", np.zeros((10, 5)))
    with pytest.raises(InputError, match=r"expected the released float64 N×6 array \(x, y, p, t_us, id, class\)"):
        load_sequence(d, format="evflying")
    (d / "coordinates.txt").unlink()
    np.save(d / "3.npy", evflying_array(10, 1000, seed=1))
    with pytest.raises(InputError, match="has 3.npy but no coordinates.txt"):
        find_sequences(tmp_path, format="evflying")


# ---------------------------------------------------------------------------------------------------------------
# 8. decoders are optional extras: a missing one is one line naming the extra
@pytest.mark.parametrize("module, make", [("evt3", "raw"), ("evlib", "hdf5")])
def test_missing_decoder_names_the_extra(tmp_path, monkeypatch, capsys, module, make):
    if make == "raw":
        raw_sequence(tmp_path / "FRED" / "0", time_high_from=2, span_us=100_000)
    else:
        write_fred_release(tmp_path / "FRED", "train", "0")
    monkeypatch.setitem(sys.modules, module, None)  # import raises ImportError
    rc, _, err = check_cli(capsys, tmp_path / "FRED", "--format", "fred")
    assert rc == 2 and len(err) == 1
    assert f"needs the '{module}' package, which is not installed: pip install 'chronofuse-simbench[fred]'" in err[0]


def test_decoders_are_extras_not_requirements():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    deps = " ".join(meta["dependencies"])
    extras = meta["optional-dependencies"]
    assert "evt3" not in deps and "expelliarmus" not in deps and "evlib" not in deps
    assert any(r.startswith("evt3") for r in extras["fred"]) and any(r.startswith("evlib") for r in extras["fred"])
    assert any(r.startswith("expelliarmus") for r in extras["test"])


# ---------------------------------------------------------------------------------------------------------------
# the report, and one line + exit 2 on a broken layout
@needs_evlib
def test_check_report_on_the_fred_release(tmp_path, capsys):
    write_fred_release(tmp_path / "FRED", "train", "36")
    rc, out, err = check_cli(capsys, tmp_path / "FRED", "--format", "fred", "--out", tmp_path / "r.json")
    assert rc == 0 and err == []
    for line in ("  sequences      1", "  events         20254", "    drone          8",
                 "  sequence       label span           event span",
                 "    36           0.000..0.233 s       0.001..0.271 s       20254       8"):
        assert line in out, line
    assert "warning" not in out


@needs_evlib
def test_check_fred_hdf5_in_a_fresh_process(tmp_path):
    """evlib's package __init__ re-registers hdf5plugin's filters, which fails while a Blosc dataset is open; the
    loader uses evlib's compiled core only, so a first decode in a fresh interpreter works."""
    write_fred_release(tmp_path / "FRED", "train", "36")
    code = ("import sys; from chronofuse.cli import main; rc = main(sys.argv[1:]); "
            "print('evlib package imported' if 'polars' in sys.modules else 'core only'); raise SystemExit(rc)")
    r = subprocess.run([sys.executable, "-c", code, "datasets", "check", str(tmp_path / "FRED"), "--format", "fred"],
                       capture_output=True, text=True, timeout=300, cwd=REPO,
                       env={**os.environ, "CHRONOFUSE_CACHE_DIR": str(tmp_path / "c")})
    assert r.returncode == 0, r.stderr
    assert "  events         20254" in r.stdout and r.stdout.strip().endswith("core only")


def _truncated_gen4(root: Path) -> None:
    write_gen4_td_h5(root / "test", "s", events(np.arange(0, 100_000, 10)))
    p = root / "test" / "s_td.h5"
    p.write_bytes(p.read_bytes()[:4000])


def _zipped_fred(root: Path) -> None:
    (root / "train").mkdir(parents=True)
    (root / "train" / "36.zip").write_bytes(b"PK\x03\x04")


def _fred_without_coordinates(root: Path) -> None:
    write_fred_release(root, "train", "36")
    (root / "train" / "36" / "coordinates.txt").unlink()


def _evflying_wrong_shape(root: Path) -> None:
    write_evflying_release(root, "Train", "0", np.zeros((20, 3)))


def _zipped_evflying(root: Path) -> None:
    (root / "Test").mkdir(parents=True)
    (root / "Test" / "24.zip").write_bytes(b"PK\x03\x04")


@pytest.mark.parametrize("make, fmt, message", [
    (_truncated_gen4, "gen4", "cannot open as HDF5 (truncated or corrupt?)"),
    (_zipped_fred, "fred", "1 .zip archive(s) (e.g. train/36.zip) but no unpacked sequence: unzip each in place"),
    (_fred_without_coordinates, "fred", "train/36: has Event/ data but no coordinates.txt"),
    (_evflying_wrong_shape, "evflying", "expected the released float64 N×6 array"),
    (_zipped_evflying, "evflying", "1 .zip archive(s) (e.g. Test/24.zip) but no unpacked sequence"),
])
def test_broken_layouts_are_one_line_and_exit_2(tmp_path, capsys, make, fmt, message):
    make(tmp_path / "d")
    rc, out, err = check_cli(capsys, tmp_path / "d", "--format", fmt)
    assert rc == 2 and len(err) == 1 and message in err[0], err
    assert err[0].startswith("chronofuse datasets: error: ")
