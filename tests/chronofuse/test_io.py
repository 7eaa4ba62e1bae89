"""Round-trip and robustness tests of chronofuse.io (events.h5, labels.npy)."""

import h5py
import hdf5plugin  # noqa: F401
import numpy as np
import pytest

from chronofuse.errors import InputError
from chronofuse.io import (
    BBOX_DTYPE,
    EVENT_DTYPE,
    EventsReader,
    EventsWriter,
    load_labels,
    make_events,
    ms_to_idx_from_times,
    read_events,
    save_labels,
    write_events,
)


def _random_events(n, seed=0, t_max=2_000_000, w=64, h=48):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, t_max, n))
    return make_events(t, rng.integers(0, w, n), rng.integers(0, h, n), rng.integers(0, 2, n))


def test_dtypes_match_contract():
    assert EVENT_DTYPE == np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])
    assert BBOX_DTYPE.itemsize == 40
    assert BBOX_DTYPE.names == ("t", "x", "y", "w", "h", "class_id", "track_id", "class_confidence")


def test_roundtrip_chunked_appends_and_ms_to_idx(tmp_path):
    ev = _random_events(50_000)
    path = tmp_path / "events.h5"
    with EventsWriter(path, 48, 64, chunk_events=1000) as w:
        for i in range(0, ev.size, 777):
            w.append(ev[i:i + 777])
        w.close(duration_us=2_000_000)
    back = read_events(path)
    np.testing.assert_array_equal(back, ev)
    with h5py.File(path, "r") as f:
        assert f["events/t"].dtype == np.int64 and f["events/x"].dtype == np.uint16
        assert f["events/p"].dtype == np.uint8 and int(f["events/height"][()]) == 48
        ms = f["ms_to_idx"][()]
        assert ms.dtype == np.uint64
    np.testing.assert_array_equal(ms, ms_to_idx_from_times(ev["t"], ms.size))
    t = ev["t"]
    for m in range(1, ms.size):  # DSEC definition
        i = int(ms[m])
        assert i == len(t) or t[i] >= m * 1000
        assert i == 0 or t[i - 1] < m * 1000


@pytest.mark.parametrize("t0,t1", [(0, 1), (123_456, 789_012), (1_999_000, 5_000_000), (500, 500), (-10, 20)])
def test_window_reads(tmp_path, t0, t1):
    ev = _random_events(20_000, seed=1)
    path = write_events(tmp_path / "e.h5", ev, 48, 64)
    with EventsReader(path) as r:
        got = r.read(t0, t1)
    want = ev[(ev["t"] >= t0) & (ev["t"] < t1)]
    np.testing.assert_array_equal(got, want)


def test_exception_inside_writer_leaves_old_file(tmp_path):
    path = tmp_path / "events.h5"
    ev = _random_events(100)
    write_events(path, ev, 48, 64)
    with pytest.raises(RuntimeError):
        with EventsWriter(path, 48, 64) as w:
            w.append(_random_events(10, seed=5))
            raise RuntimeError("boom")
    np.testing.assert_array_equal(read_events(path), ev)
    assert [p.name for p in tmp_path.iterdir()] == ["events.h5"]


def test_bad_appends(tmp_path):
    w = EventsWriter(tmp_path / "x.h5", 48, 64)
    with pytest.raises(InputError, match="monotonic"):
        w.append(make_events([5, 3], [0, 0], [0, 0], [0, 1]))
    w.append(make_events([10], [0], [0], [1]))
    with pytest.raises(InputError, match="precedes"):
        w.append(make_events([9], [0], [0], [1]))
    with pytest.raises(InputError, match="outside width"):
        w.append(make_events([11], [64], [0], [1]))
    with pytest.raises(InputError, match="EVENT_DTYPE"):
        w.append(np.zeros(3, dtype=np.float32))
    w.abort()


def test_truncated_and_corrupt_files(tmp_path):
    path = write_events(tmp_path / "e.h5", _random_events(30_000), 48, 64)
    data = path.read_bytes()
    trunc = tmp_path / "trunc.h5"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="trunc.h5"):
        EventsReader(trunc).read_all()
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an hdf5 file" * 100)
    with pytest.raises(InputError, match="cannot open"):
        EventsReader(junk)
    with pytest.raises(InputError, match="not found"):
        EventsReader(tmp_path / "missing.h5")
    with h5py.File(tmp_path / "nox.h5", "w") as f:
        f.create_dataset("events/t", data=np.arange(3))
    with pytest.raises(InputError, match="/events/x"):
        EventsReader(tmp_path / "nox.h5")


def test_labels_roundtrip_and_errors(tmp_path):
    b = np.zeros(3, BBOX_DTYPE)
    b["t"] = [0, 10, 10]
    b["w"] = b["h"] = 5
    save_labels(tmp_path / "labels.npy", b)
    np.testing.assert_array_equal(load_labels(tmp_path / "labels.npy"), b)
    np.save(tmp_path / "bad.npy", np.zeros(3))
    with pytest.raises(InputError, match="BBOX_DTYPE"):
        load_labels(tmp_path / "bad.npy")
    (tmp_path / "corrupt.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(InputError, match="cannot read"):
        load_labels(tmp_path / "corrupt.npy")


def test_atomic_directory_replaces_only_on_success(tmp_path):
    from chronofuse.fileio import atomic_directory

    dst = tmp_path / "seq"
    with atomic_directory(dst) as tmp:
        (tmp / "a.txt").write_text("one")
    assert (dst / "a.txt").read_text() == "one"
    with pytest.raises(RuntimeError):
        with atomic_directory(dst) as tmp:
            (tmp / "a.txt").write_text("two")
            raise RuntimeError("boom")
    assert (dst / "a.txt").read_text() == "one"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]
    with atomic_directory(dst) as tmp:
        (tmp / "b.txt").write_text("three")
    assert sorted(p.name for p in dst.iterdir()) == ["b.txt"]
