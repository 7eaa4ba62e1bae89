"""Real-dataset loaders (gen4 .dat/.h5, rvt, fred EVT3/h5, evflying): tiny files written here in each format.

The released layouts (RVT ds2, FRED's HDF5/splits/clock, EV-Flying N×6, ...) are in test_datasets_released.py."""

from __future__ import annotations

import json

import h5py
import hdf5plugin
import numpy as np
import pytest

from chronofuse.cli import main as cli_main
from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.datasets.check import check_dataset
from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE, EVENT_DTYPE

import released_layouts

H, W = 720, 1280


@pytest.fixture(autouse=True)
def _cache_in_tmp(tmp_path, monkeypatch):
    """Decoded events and time corrections go to a temporary cache, never the user's."""
    monkeypatch.setenv("CHRONOFUSE_CACHE_DIR", str(tmp_path / "_cache"))


def random_events(n: int, t_max: int, seed: int, height: int = H, width: int = W) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.zeros(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, t_max, n))
    ev["x"] = rng.integers(0, width, n)
    ev["y"] = rng.integers(0, height, n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


def assert_events_equal(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == EVENT_DTYPE and b.dtype == EVENT_DTYPE
    assert a.size == b.size
    for f in "txyp":
        np.testing.assert_array_equal(a[f], b[f], err_msg=f)


def assert_windows(seq, ev: np.ndarray, edges) -> None:
    """read_events(t0, t1) equals the filtered full array for every window."""
    for t0, t1 in zip(edges[:-1], edges[1:]):
        want = ev[(ev["t"] >= t0) & (ev["t"] < t1)]
        assert_events_equal(seq.read_events(int(t0), int(t1)), want)


# ---------------------------------------------------------------------------------------------------------------
# Gen4: spec-exact DAT encoder
def write_dat(path, ev: np.ndarray, height: int | None = H, width: int | None = W, ev_size: int = 8) -> None:
    head = "% Date 2019-01-01 00:00:00\n% Version 2\n"
    if height is not None:
        head += f"% Height {height}\n% Width {width}\n"
    rec = np.zeros(ev.size, dtype=[("t", "<u4"), ("v", "<i4")])
    rec["t"] = ev["t"]
    v = ev["x"].astype(np.int64) | (ev["y"].astype(np.int64) << 14) | (ev["p"].astype(np.int64) << 28)
    rec["v"] = v.astype(np.int32)
    with open(path, "wb") as f:
        f.write(head.encode() + bytes([0x0C, ev_size]) + rec.tobytes())


def gen4_boxes(n: int, seed: int, t_max: int, legacy: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    dt = ([("ts", "<u8"), ("x", "<f4"), ("y", "<f4"), ("w", "<f4"), ("h", "<f4"), ("class_id", "u1"),
           ("confidence", "<f4"), ("track_id", "<u4")] if legacy else BBOX_DTYPE)
    b = np.zeros(n, dt)
    b["ts" if legacy else "t"] = np.sort(rng.integers(0, t_max, n))
    b["x"], b["y"] = rng.uniform(0, W - 200, n), rng.uniform(0, H - 200, n)
    b["w"], b["h"] = rng.uniform(5, 150, n), rng.uniform(5, 150, n)
    b["class_id"] = rng.integers(0, 7, n)
    b["confidence" if legacy else "class_confidence"] = rng.uniform(0.5, 1, n)
    b["track_id"] = np.arange(n)
    return b


def test_gen4_dat_roundtrip_windows_and_reference(tmp_path):
    ev = random_events(5000, 3_000_000, seed=1)
    write_dat(tmp_path / "seqA_td.dat", ev)
    boxes = gen4_boxes(40, seed=2, t_max=3_000_000)
    np.save(tmp_path / "seqA_bbox.npy", boxes)
    assert find_sequences(tmp_path, format="gen4") == [tmp_path / "seqA_td.dat"]
    with load_sequence(tmp_path / "seqA_td.dat", format="gen4", keep_classes=None) as seq:
        assert (seq.height, seq.width, seq.name) == (H, W, "seqA")
        assert_events_equal(seq.read_index(0, seq.num_events), ev)
        assert_windows(seq, ev, np.arange(0, 3_100_000, 50_000))
        assert_events_equal(seq.read_events(-5, 10**12), ev)
        np.testing.assert_array_equal(seq.labels, boxes)
        assert seq.meta["window_us"] == 50_000 and len(seq.class_names) == 7
    # an independent DAT decoder (expelliarmus) reads our encoder's file the same way
    from expelliarmus import Wizard

    ref = Wizard(encoding="dat").read(tmp_path / "seqA_td.dat")
    for f in "txyp":
        np.testing.assert_array_equal(ref[f], ev[f])


def test_gen4_h5_legacy_boxes_filters_and_downsampling(tmp_path):
    ev = random_events(3000, 2_000_000, seed=3)
    with h5py.File(tmp_path / "s_td.h5", "w") as f:  # no height/width, polarity -1/1, Blosc
        g = f.create_group("events")
        for k in "txy":
            g.create_dataset(k, data=ev[k], **hdf5plugin.Blosc())
        g.create_dataset("p", data=np.where(ev["p"] == 1, 1, -1).astype(np.int8))
    legacy = gen4_boxes(60, seed=4, t_max=2_000_000, legacy=True)
    np.save(tmp_path / "s_bbox.npy", legacy)
    seq = load_sequence(tmp_path / "s_td.h5", format="gen4")
    assert (seq.height, seq.width) == (H, W)
    assert_events_equal(seq.read_events(0, 2_000_000), ev)
    keep = legacy[legacy["class_id"] < 3]
    np.testing.assert_array_equal(seq.labels["t"], keep["ts"])
    np.testing.assert_array_equal(seq.labels["class_confidence"], keep["confidence"])
    assert seq.class_names == ["pedestrian", "two-wheeler", "car"]
    seq.close()
    # Prophesee evaluation filter at full resolution
    seq = load_sequence(tmp_path / "s_td.h5", format="gen4", filter_boxes=True)
    w, h = keep["w"].astype(np.float64), keep["h"].astype(np.float64)
    m = (keep["ts"] > 500_000) & (w * w + h * h >= 3600) & (w >= 20) & (h >= 20)
    assert 0 < m.sum() < keep.size
    np.testing.assert_array_equal(seq.labels["t"], keep["ts"][m])
    seq.close()
    # x2 downsampling
    seq = load_sequence(tmp_path / "s_td.h5", format="gen4", downsample=True)
    assert (seq.height, seq.width) == (H // 2, W // 2)
    got = seq.read_events(0, 2_000_000)
    np.testing.assert_array_equal(got["x"], ev["x"] // 2)
    np.testing.assert_array_equal(got["y"], ev["y"] // 2)
    np.testing.assert_allclose(seq.labels["w"], keep["w"] / 2)
    assert seq.meta["eval_filter"]["min_box_diag"] == 30
    seq.close()


def test_bisect_left_matches_searchsorted():
    from chronofuse.datasets.gen4 import bisect_left

    rng = np.random.default_rng(0)
    rec = np.zeros(50_000, [("t", "<u4"), ("v", "<i4")])
    rec["t"] = np.sort(rng.integers(0, 3000, rec.size))  # many duplicates; a strided column
    for v in [-1, 0, 1, 1500, 2999, 3000, 10**6] + rng.integers(0, 3000, 50).tolist():
        assert bisect_left(rec["t"], max(v, 0)) == int(np.searchsorted(rec["t"].copy(), max(v, 0)))


def test_gen4_bad_files(tmp_path):
    ev = random_events(100, 100_000, seed=5)
    np.save(tmp_path / "a_bbox.npy", gen4_boxes(3, 0, 100_000))
    write_dat(tmp_path / "a_td.dat", ev)
    data = (tmp_path / "a_td.dat").read_bytes()
    (tmp_path / "a_td.dat").write_bytes(data[:-3])
    with pytest.raises(InputError, match="truncated"):
        load_sequence(tmp_path / "a_td.dat", format="gen4")
    write_dat(tmp_path / "a_td.dat", ev, ev_size=16)
    with pytest.raises(InputError, match="event size"):
        load_sequence(tmp_path / "a_td.dat", format="gen4")
    write_dat(tmp_path / "a_td.dat", ev)
    np.save(tmp_path / "a_bbox.npy", np.zeros(3, [("t", "<i8"), ("x", "<f4")]))
    with pytest.raises(InputError, match="lacks field"):
        load_sequence(tmp_path / "a_td.dat", format="gen4")
    (tmp_path / "a_bbox.npy").write_bytes(b"not numpy")
    with pytest.raises(InputError, match="cannot read boxes"):
        load_sequence(tmp_path / "a_td.dat", format="gen4")
    (tmp_path / "a_bbox.npy").unlink()
    with pytest.raises(InputError, match="not found"):
        load_sequence(tmp_path / "a_td.dat", format="gen4")


# ---------------------------------------------------------------------------------------------------------------
# FRED: spec-exact EVT3 encoder (docs.prophesee.ai "EVT 3.0 Format"): 16-bit little-endian words, type in bits 15..12
def encode_evt3(ev: np.ndarray, height: int = H, width: int = W, header: bool = True, trigger_every: int = 0
                ) -> bytes:
    """Spec-exact EVT3 of EVENT_DTYPE events (`released_layouts.encode_evt3` from TIME_HIGH 0)."""
    return released_layouts.encode_evt3(ev["t"], ev["x"], ev["y"], ev["p"], height=height, width=width,
                                        header=header, trigger_every=trigger_every)


def fred_events(seed: int, t_max: int) -> np.ndarray:
    ev = random_events(3000, t_max, seed)
    rng = np.random.default_rng(seed + 100)
    rows = []  # vectorised runs: same t, y, p and neighbouring x
    for t0 in rng.integers(0, t_max, 20):
        x0, y0, p0 = int(rng.integers(0, W - 12)), int(rng.integers(0, H)), int(rng.integers(0, 2))
        xs = np.sort(rng.choice(12, size=int(rng.integers(2, 9)), replace=False)) + x0
        rows += [(t0, xx, y0, p0) for xx in xs]
    vec = np.array(rows, dtype=[("t", "<i8"), ("x", "<i8"), ("y", "<i8"), ("p", "<i8")]).astype(EVENT_DTYPE)
    out = np.concatenate([ev, vec])
    return out[np.argsort(out["t"], kind="stable")]


COORDS = """0.0: 10.0, 20.0, 50.5, 60.0, 1, DJI Mini 2
0.0: 100, 200, 130, 260, 2, DarwinFPV cineape20
0.033333: 11.0, 21.0, 51.0, 61.0, 1, DJI Mini 2
# a comment line

0.066667: 12, 22, 52, 62, 1
0.1: 13, 23, 53, 63
"""


def make_fred_seq(folder, ev: np.ndarray, coords: str = COORDS, raw: bool = True, trigger_every: int = 0) -> None:
    (folder / "Event").mkdir(parents=True)
    (folder / "coordinates.txt").write_text(coords)
    if raw:
        (folder / "Event" / "events.raw").write_bytes(encode_evt3(ev, trigger_every=trigger_every))
    else:
        from chronofuse.io import write_events

        write_events(folder / "Event" / "events.h5", ev, H, W)


def test_fred_evt3_roundtrip_cache_and_labels(tmp_path):
    ev = fred_events(seed=7, t_max=20_000_000)  # > 2^24 µs: the 24-bit EVT3 time base wraps once
    make_fred_seq(tmp_path / "data" / "0", ev, trigger_every=97)  # trigger words are not CD events
    cache = tmp_path / "cache"
    seq = load_sequence(tmp_path / "data" / "0", format="fred", cache_dir=cache)
    assert (seq.height, seq.width, seq.meta["source"]) == (H, W, "evt3")
    assert_events_equal(seq.read_index(0, seq.num_events), ev)
    assert_windows(seq, ev, np.arange(0, 20_100_000, 33_333 * 15))
    assert seq.meta["window_us"] == 33_333
    cached = list(cache.iterdir())
    assert len(cached) == 1
    seq.close()
    mtime = cached[0].stat().st_mtime_ns
    seq = load_sequence(tmp_path / "data" / "0", format="fred", cache_dir=cache)  # reuses the cache
    assert cached[0].stat().st_mtime_ns == mtime and len(list(cache.iterdir())) == 1
    b = seq.labels
    np.testing.assert_array_equal(b["t"], [0, 0, 33333, 66667, 100000])
    np.testing.assert_allclose(b["x"], [10, 100, 11, 12, 13])
    np.testing.assert_allclose(b["w"], [40.5, 30, 40, 40, 40])
    np.testing.assert_allclose(b["h"], [40, 60, 40, 40, 40])
    np.testing.assert_array_equal(b["track_id"], [1, 2, 1, 1, 0])
    np.testing.assert_array_equal(b["class_id"], 0)
    assert seq.meta["models"]["DJI Mini 2"] == 2 and seq.class_names == ["drone"]
    seq.close()
    seq = load_sequence(tmp_path / "data" / "0", format="fred", cache_dir=cache,
                        class_map={"DJI Mini 2": 0, "darwinfpv cineape20": 1, "": 2})
    np.testing.assert_array_equal(seq.labels["class_id"], [0, 1, 0, 2, 2])
    seq.close()
    with pytest.raises(InputError, match="not in class_map"):
        load_sequence(tmp_path / "data" / "0", format="fred", cache_dir=cache, class_map={"DJI Mini 2": 0})


def test_fred_h5_splits_and_time_origin(tmp_path):
    root = tmp_path / "FRED"
    evs = {}
    for name in ("1", "2", "3"):
        evs[name] = fred_events(seed=int(name), t_max=300_000)
        evs[name]["t"] += 5_000
        make_fred_seq(root / "train" / name, evs[name], raw=False)
    (root / "dataset_splits" / "canonical").mkdir(parents=True)  # the released split files (miccunifi/FRED)
    (root / "dataset_splits" / "canonical" / "test_split.txt").write_text("3/\ntrain/1\n")
    (root / "challenging.txt").write_text("2, 3\n")
    assert find_sequences(root, format="fred") == [root / "train" / n for n in ("1", "2", "3")]
    assert find_sequences(root, format="fred", split="canonical_test") == [root / "train" / "3", root / "train" / "1"]
    assert find_sequences(root, format="fred", split="train") == [root / "train" / n for n in ("1", "2", "3")]
    assert find_sequences(root, format="fred", split_file=root / "challenging.txt") == [root / "train" / "2",
                                                                                      root / "train" / "3"]
    (root / "bad.txt").write_text("1\n99\n")
    with pytest.raises(InputError, match="'99' not found"):
        find_sequences(root, format="fred", split_file="bad.txt")
    seq = load_sequence(root / "train" / "2", format="fred")
    assert seq.meta["source"] == "h5"
    assert_events_equal(seq.read_events(0, 10**9), evs["2"])
    seq.close()
    seq = load_sequence(root / "train" / "2", format="fred", time_origin="first_event")
    shifted = evs["2"].copy()
    shifted["t"] -= evs["2"]["t"][0]
    assert_windows(seq, shifted, [0, 1000, 50_000, 10**9])
    seq.close()


@pytest.mark.parametrize("line, msg", [("0.1 10, 20, 30, 40", "expected 'time"),
                                       ("abc: 10, 20, 30, 40", "time 'abc'"),
                                       ("0.1: 10, 20, 30", "4 to 6"),
                                       ("0.1: 10, 20, 5, 40, 1, m", "x2 < x1"),
                                       ("0.1: 10, nan, 30, 40", "not finite"),
                                       ("-1: 10, 20, 30, 40", "negative time"),
                                       ("0.1: 10, 20, 30, 40, 1.5, m", "id must be")])
def test_coordinates_errors_name_the_line(tmp_path, line, msg):
    from chronofuse.datasets.labels_txt import read_coordinates

    (tmp_path / "coordinates.txt").write_text("0.0: 1, 2, 3, 4\n" + line + "\n")
    with pytest.raises(InputError, match=msg) as exc:
        read_coordinates(tmp_path / "coordinates.txt")
    assert "coordinates.txt:2" in str(exc.value)


def test_fred_corrupt_raw(tmp_path):
    ev = fred_events(seed=9, t_max=100_000)
    make_fred_seq(tmp_path / "s", ev)
    raw = tmp_path / "s" / "Event" / "events.raw"
    data = raw.read_bytes()
    raw.write_bytes(data[:-1])  # half a word
    with pytest.raises(InputError, match="cannot decode EVT3"):
        load_sequence(tmp_path / "s", format="fred", cache_dir=tmp_path / "c")
    raw.write_bytes(b"% evt 2.0\n% format EVT2;height=720;width=1280\n% end\n" + b"\0" * 64)
    with pytest.raises(InputError, match="not an EVT 3.0"):
        load_sequence(tmp_path / "s", format="fred", cache_dir=tmp_path / "c")
    raw.write_bytes(encode_evt3(ev, header=True).replace(b"height=720", b"height=100").replace(b"720\n", b"100\n"))
    with pytest.raises(InputError, match="invalid"):  # rows >= 100 no longer fit the declared sensor
        load_sequence(tmp_path / "s", format="fred", cache_dir=tmp_path / "c")
    assert not [p for p in (tmp_path / "c").iterdir() if p.suffix == ".h5"]  # nothing half-written is cached
    (tmp_path / "s" / "Event" / "events.raw").unlink()
    with pytest.raises(InputError, match="no events"):
        load_sequence(tmp_path / "s", format="fred")


# ---------------------------------------------------------------------------------------------------------------
# EV-Flying
EVF_COORDS = ("0.0: 10, 20, 40, 50, 1, 1\n0.0: 200, 200, 260, 240, 2, 3\n0.05: 12, 22, 42, 52, 1, 1.0\n"
              "0.1: 5, 5, 9, 9, 3, 2\n")


def write_evflying(folder, arr: np.ndarray, coords: str = EVF_COORDS) -> None:
    folder.mkdir(parents=True)
    np.save(folder / f"{folder.name}.npy", arr)
    (folder / "coordinates.txt").write_text(coords)


def test_evflying_layouts_roundtrip(tmp_path):
    ev = random_events(4000, 400_000, seed=11)
    pol = np.where(ev["p"] == 1, 1, -1)
    shuffled = np.zeros(ev.size, [("p", "<i2"), ("y", "<u2"), ("t", "<i8"), ("x", "<u2")])
    for k in "txy":
        shuffled[k] = ev[k]
    shuffled["p"] = pol
    write_evflying(tmp_path / "test" / "bird_01", shuffled)
    txyp = np.stack([ev["t"], ev["x"], ev["y"], pol], axis=1).astype(np.int64)
    write_evflying(tmp_path / "test" / "drone_02", txyp)
    xytp = np.stack([ev["x"], ev["y"], ev["t"] / 1e6, ev["p"]], axis=1)  # float seconds, 0/1 polarity
    write_evflying(tmp_path / "train" / "insect_03", xytp)
    assert find_sequences(tmp_path, format="evflying", split="test") == [tmp_path / "test" / "bird_01",
                                                                         tmp_path / "test" / "drone_02"]
    assert len(find_sequences(tmp_path, format="evflying")) == 3
    edges = [0, 1, 33_333, 100_000, 250_001, 10**9]
    for name, opts in (("test/bird_01", {}), ("test/drone_02", {}), ("train/insect_03", {"time_unit": "s"})):
        with load_sequence(tmp_path / name, format="evflying", **opts) as seq:
            assert_events_equal(seq.read_index(0, seq.num_events), ev)
            assert_windows(seq, ev, edges)
            assert seq.class_names == ["drone", "bird", "insect"]
            np.testing.assert_array_equal(seq.labels["class_id"], [1, 0, 1, 2])
            np.testing.assert_array_equal(seq.labels["t"], [0, 0, 50_000, 100_000])
    assert load_sequence(tmp_path / "train/insect_03", format="evflying", time_unit="s").meta["layout"] == "xytp"


def test_evflying_bad_inputs(tmp_path):
    ev = random_events(50, 1000, seed=12)
    tiny = np.stack([ev["t"] // 100, ev["x"] // 200, np.sort(ev["y"] // 200), ev["p"]], axis=1)  # both monotone
    tiny[:, 1] = np.sort(tiny[:, 1])
    write_evflying(tmp_path / "a", tiny)
    with pytest.raises(InputError, match="cannot tell the time column"):
        load_sequence(tmp_path / "a", format="evflying")
    assert load_sequence(tmp_path / "a", format="evflying", columns="txyp").num_events == 50
    write_evflying(tmp_path / "b", np.zeros((10, 3)))
    with pytest.raises(InputError, match="N×4"):
        load_sequence(tmp_path / "b", format="evflying")
    write_evflying(tmp_path / "c", np.stack([ev["t"], ev["x"], ev["y"], ev["p"]], 1), coords="0.0: 1, 2, 3, 4, 1, 7\n")
    with pytest.raises(InputError, match=r"class '7'"):
        load_sequence(tmp_path / "c", format="evflying")
    (tmp_path / "c" / "coordinates.txt").write_text(EVF_COORDS)
    (tmp_path / "c" / "c.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(InputError, match="cannot read events"):
        load_sequence(tmp_path / "c", format="evflying")


# ---------------------------------------------------------------------------------------------------------------
# RVT preprocessed layout
def write_rvt(seq_dir, n_repr: int = 6, h: int = 24, w: int = 32) -> tuple[np.ndarray, np.ndarray]:
    rdir = seq_dir / "event_representations_v2" / "stacked_histogram_dt=50_nbins=10"
    ldir = seq_dir / "labels_v2"
    rdir.mkdir(parents=True)
    ldir.mkdir(parents=True)
    data = np.random.default_rng(0).integers(0, 11, (n_repr, 20, h, w)).astype(np.uint8)
    with h5py.File(rdir / "event_representations.h5", "w") as f:
        f.create_dataset("data", data=data, chunks=(1, 20, h, w), **hdf5plugin.Blosc(cname="zstd"))
    repr_t = np.arange(1, n_repr + 1, dtype=np.int64) * 50_000
    np.save(rdir / "timestamps_us.npy", repr_t)
    np.save(rdir / "objframe_idx_2_repr_idx.npy", np.array([1, 3], np.int64))
    labels = np.zeros(3, BBOX_DTYPE)
    labels["t"] = [100_000, 100_000, 200_000]
    labels["x"], labels["w"], labels["h"], labels["class_id"] = [1, 2, 3], 4, 5, [0, 1, 0]
    np.savez(ldir / "labels.npz", labels=labels, objframe_idx_2_label_idx=np.array([0, 2], np.int64))
    np.save(ldir / "timestamps_us.npy", np.array([100_000, 200_000], np.int64))
    return data, labels


def test_rvt_layout(tmp_path):
    data, labels = write_rvt(tmp_path / "test" / "seq0")
    assert find_sequences(tmp_path, format="rvt") == [tmp_path / "test" / "seq0"]
    with load_sequence(tmp_path / "test" / "seq0", format="rvt", class_names=["drone", "bird"]) as seq:
        assert (seq.height, seq.width, seq.num_histograms, seq.dt_us, seq.nbins) == (24, 32, 6, 50_000, 10)
        np.testing.assert_array_equal(seq.labels, labels)
        np.testing.assert_array_equal(seq.read_histograms(0, 6), data)
        np.testing.assert_array_equal(seq.histogram_at(199_999), data[2])  # latest window ending <= t
        np.testing.assert_array_equal(seq.histogram_at(200_000), data[3])
        assert not seq.histogram_at(49_999).any()
        np.testing.assert_array_equal(seq.frame_labels(0), labels[:2])
        assert seq.objframe_idx_2_repr_idx.tolist() == [1, 3]
        with pytest.raises(InputError, match="stacked histograms, not events"):
            seq.read_events(0, 1000)
    np.save(tmp_path / "test" / "seq0" / "labels_v2" / "timestamps_us.npy", np.array([1], np.int64))
    with pytest.raises(InputError, match="disagree in length"):
        load_sequence(tmp_path / "test" / "seq0", format="rvt")


# ---------------------------------------------------------------------------------------------------------------
# `chronofuse datasets check`
def test_check_cli_stats_and_errors(tmp_path, capsys):
    root = tmp_path / "FRED"
    for name in ("1", "2"):
        make_fred_seq(root / name, fred_events(seed=int(name), t_max=200_000))
    cache = str(tmp_path / "cache")
    assert cli_main(["datasets", "check", str(root), "--format", "fred", "--cache-dir", cache,
                     "--out", str(tmp_path / "stats.json")]) == 0
    out = capsys.readouterr().out
    rep = check_dataset(root, "fred", cache_dir=cache).as_dict()
    assert rep["sequences"] == 2 and rep["events"] == sum(fred_events(k, 200_000).size for k in (1, 2))
    assert rep["boxes_per_class"] == {"drone": 10}
    assert f"events         {rep['events']}" in out
    assert json.loads((tmp_path / "stats.json").read_text())["events"] == rep["events"]
    # --json prints the statistics as JSON
    assert cli_main(["datasets", "check", str(root), "--format", "fred", "--cache-dir", cache, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["events"] == rep["events"]
    # a box wholly outside the frame is a hard error: exit 2, one line
    (root / "2" / "coordinates.txt").write_text("0.0: 2000, 10, 2100, 50, 1, m\n")
    assert cli_main(["datasets", "check", str(root), "--format", "fred", "--cache-dir", cache]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "outside the 1280x720 frame" in err[0]
    assert cli_main(["datasets", "check", str(root), "--format", "fred", "--cache-dir", cache,
                     "--keep-going"]) == 2
    assert "1 of 2 sequences have problems" in capsys.readouterr().err
    # non-monotonic events in a Gen4 .dat
    ev = random_events(200, 100_000, seed=3)
    ev["t"][50], ev["t"][51] = ev["t"][51] + 10, ev["t"][50]
    write_dat(tmp_path / "g" / "x_td.dat" if (tmp_path / "g").mkdir() is None else None, ev)
    np.save(tmp_path / "g" / "x_bbox.npy", gen4_boxes(2, 0, 100_000))
    assert cli_main(["datasets", "check", str(tmp_path / "g"), "--format", "gen4"]) == 0  # RVT's clamp, counted
    assert "1 event time(s) went back and were clamped" in capsys.readouterr().out
    assert cli_main(["datasets", "check", str(tmp_path / "g"), "--format", "gen4", "--strict-time"]) == 2
    assert "time goes back at event 51" in capsys.readouterr().err
    assert cli_main(["datasets", "check", str(tmp_path / "nope"), "--format", "evflying"]) == 2


def test_check_each_format_counts(tmp_path):
    ev = random_events(3000, 400_000, seed=21)
    (tmp_path / "gen4").mkdir()
    write_dat(tmp_path / "gen4" / "a_td.dat", ev)
    boxes = gen4_boxes(30, 1, 400_000)
    boxes["x"][0] = -10  # partly outside: counted, not an error
    np.save(tmp_path / "gen4" / "a_bbox.npy", boxes)
    rep = check_dataset(tmp_path / "gen4", "gen4").as_dict()
    kept = boxes[boxes["class_id"] < 3]
    names = ["pedestrian", "two-wheeler", "car"]
    assert rep["events"] == ev.size and rep["boxes"] == kept.size
    assert rep["boxes_per_class"] == {names[c]: int((kept["class_id"] == c).sum()) for c in np.unique(kept["class_id"])}
    assert rep["boxes_partly_outside"] == int(kept["x"][0] < 0)
    assert rep["duration_s"] == pytest.approx(max(int(ev["t"][-1]), int(kept["t"][-1])) / 1e6 + 1e-6)
    write_evflying(tmp_path / "evf" / "test" / "s", np.stack([ev["t"], ev["x"], ev["y"], ev["p"]], 1))
    rep = check_dataset(tmp_path / "evf", "evflying").as_dict()
    assert rep["events"] == ev.size and rep["boxes_per_class"] == {"bird": 2, "drone": 1, "insect": 1}
    write_rvt(tmp_path / "rvt" / "test" / "q")
    rep = check_dataset(tmp_path / "rvt", "rvt").as_dict()
    assert rep["sequences"] == 1 and rep["events"] == 0 and rep["boxes_per_class"] == {"0": 2, "1": 1}
    # boxes far from the events in time: a warning (clock offset), not an error
    make_fred_seq(tmp_path / "fred" / "late", ev, coords="100.0: 1, 2, 30, 40, 1, m\n", raw=False)
    rep = check_dataset(tmp_path / "fred", "fred").as_dict()
    assert any("1 of 1 boxes lie in event-free time" in w for w in rep["warnings"])
    assert any("reaches beyond the event span" in w for w in rep["warnings"])


def test_datasets_cli_needs_action(capsys):
    assert cli_main(["datasets"]) == 2
    assert "missing action" in capsys.readouterr().err
