"""chronofuse.data: step grid, half-open windows, causality, target selection, mixed batching, augmentation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from chronofuse.data import (
    AugmentConfig,
    AugmentParams,
    DataConfig,
    LabelIndex,
    MixedBatcher,
    SequenceSet,
    SequenceSteps,
    apply_to_frames,
    apply_to_targets,
    open_sequences,
    sample_params,
    step_times,
    stream_batches,
)
from chronofuse.data.synthetic import toy_sequence, write_toy_dataset, write_toy_sequence
from chronofuse.datasets import Sequence, load_sequence
from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE, make_events, write_events
from chronofuse.padding import pad_to_multiple
from chronofuse.representations import stacked_histogram
from chronofuse.units import ms_to_us


def mem_sequence(events: np.ndarray, labels: np.ndarray, h: int = 32, w: int = 32, duration: int = 500_000,
                 name: str = "mem") -> Sequence:
    """An in-memory Sequence honouring the [t0, t1) contract of read_events."""
    t = events["t"]

    def reader(t0: int, t1: int) -> np.ndarray:
        return events[np.searchsorted(t, t0, "left"):np.searchsorted(t, t1, "left")]

    return Sequence(name=name, height=h, width=w, duration_us=duration, labels=labels, reader=reader,
                    class_names=["a", "b", "c"])


def boxes(rows) -> np.ndarray:
    b = np.zeros(len(rows), dtype=BBOX_DTYPE)
    for i, r in enumerate(rows):
        b[i] = tuple(r) + (0,) * (8 - len(r))
    return b


# ------------------------------------------------------------------------------------------ config and step grid
def test_ms_to_us_rounds_half_up():
    assert ms_to_us("33.333") == 33333 and ms_to_us(33.33) == 33330 and ms_to_us(50) == 50000
    assert ms_to_us("0.0005") == 1 and ms_to_us("0.0004") == 0 and ms_to_us("1.0015") == 1002
    with pytest.raises(InputError):
        ms_to_us("abc")
    with pytest.raises(InputError):
        ms_to_us(float("nan"))


def test_step_grid_starts_at_window_and_stays_inside():
    cfg = DataConfig(window_us=50_000, stride_us=20_000)
    t = step_times(200_000, cfg)
    np.testing.assert_array_equal(t, [50_000, 70_000, 90_000, 110_000, 130_000, 150_000, 170_000, 190_000])
    assert step_times(50_000, cfg).size == 0 and step_times(50_001, cfg).tolist() == [50_000]
    assert step_times(100_000, DataConfig(window_us=50_000, stride_us=20_000, first_step_us=0))[0] == 0
    with pytest.raises(InputError):
        DataConfig(stride_us=0).validate()


def test_window_is_half_open_on_the_left():
    """X_k holds events with t in (t_k − T_win, t_k]: both boundaries checked exactly."""
    cfg = DataConfig(window_us=10_000, stride_us=10_000)
    tk = 20_000  # k = 1
    ts = [tk - 10_000, tk - 10_000 + 1, tk - 1, tk, tk + 1]
    ev = make_events(ts, [1, 2, 3, 4, 5], [0, 0, 0, 0, 0], [1, 1, 1, 1, 1])
    s = SequenceSteps(mem_sequence(ev, boxes([])), cfg)
    assert int(s.t[1]) == tk
    got = s.events(1)
    assert got["t"].tolist() == [tk - 10_000 + 1, tk - 1, tk]
    np.testing.assert_array_equal(s.histogram(1), stacked_histogram(got, 32, 32))
    assert s.histogram(1).dtype == np.uint8 and s.histogram(1).shape == (20, 32, 32)


# ------------------------------------------------------------------------------------------------- causality
def test_changing_every_event_after_tk_leaves_xk_bit_identical(tmp_path):
    """Events after t_k are rewritten (times, positions, polarities, extra events) on disk: X_0..X_k unchanged."""
    ev, lab, meta = toy_sequence(32, 32, duration_us=400_000, seed=3)
    cfg = DataConfig()
    k = 5
    tk = int(step_times(400_000, cfg)[k])
    rng = np.random.default_rng(9)
    late = ev["t"] > tk
    ev2 = ev[~late]
    n = int(late.sum()) + 500
    extra = make_events(np.sort(rng.integers(tk + 1, 400_000, n)), rng.integers(0, 32, n), rng.integers(0, 32, n),
                        rng.integers(0, 2, n))
    ev2 = np.concatenate([ev2, extra])
    for name, e in (("a", ev), ("b", ev2)):
        (tmp_path / name).mkdir()
        write_events(tmp_path / name / "events.h5", e, 32, 32, duration_us=400_000)
        np.save(tmp_path / name / "labels.npy", lab)
    sa = SequenceSteps(load_sequence(tmp_path / "a"), cfg)
    sb = SequenceSteps(load_sequence(tmp_path / "b"), cfg)
    for j in range(k + 1):
        assert np.array_equal(sa.histogram(j), sb.histogram(j)), j
    assert not np.array_equal(sa.histogram(k + 1), sb.histogram(k + 1))  # the test can fail


# ------------------------------------------------------------------------------------------- target selection
def test_targets_are_the_label_nearest_to_tk_plus_horizon():
    # label times 0, 16667, 33333, 50000, ... (60 Hz); one box each, x encodes the label time index
    lt = np.round(np.arange(40) * 1e6 / 60).astype(np.int64)
    lab = boxes([(t, float(i), 2.0, 4.0, 6.0, i % 3, 0, 1.0) for i, t in enumerate(lt)])
    cfg = DataConfig(window_us=33_333, stride_us=33_333, horizon_us=33_333)
    s = SequenceSteps(mem_sequence(make_events([], [], [], []), lab, duration=700_000), cfg)
    for k in range(len(s)):
        q = int(s.t[k]) + 33_333
        j = int(np.argmin(np.abs(lt - q)))
        if abs(int(lt[j]) - q) <= s.labels.tolerance_us:
            assert s.valid(k, future=True)
            tgt = s.fut_targets(k)
            np.testing.assert_allclose(tgt, [[j % 3, j + 2.0, 5.0, 4.0, 6.0]])  # cx = x + w/2, cy = y + h/2
        else:
            assert not s.valid(k, future=True) and s.fut_targets(k).shape == (0, 5)
    # the last labels end at 650000: later future queries have no target
    assert s.labels.tolerance_us == 8333
    assert not s.valid(len(s) - 1, future=True) and s.valid(0, future=True)
    assert s.valid(0, future=False) and int(s.obs_index[0]) == 2  # Y(t_0 = 33333) is label 2


def test_label_index_tolerance_and_ties():
    lab = boxes([(100, 0, 0, 1, 1), (100, 5, 5, 1, 1), (200, 0, 0, 1, 1), (400, 0, 0, 1, 1)])
    li = LabelIndex(lab, tolerance_us=50)
    assert li.times.tolist() == [100, 200, 400]
    assert li.nearest([100, 149, 150, 151, 300, 351, 1000, 0, 49, 50]).tolist() == [0, 0, 0, 1, -1, 2, -1, -1, -1, 0]
    assert li.targets(0).shape == (2, 5) and li.targets(-1).shape == (0, 5)
    assert LabelIndex(lab).tolerance_us == 75  # median of the spacings (100, 200) = 150 → 75
    assert LabelIndex(boxes([])).nearest([0]).tolist() == [-1]


def test_empty_frames_are_valid_targets_with_no_boxes(tmp_path):
    """Ground-truth frames without objects (the label grid) are targets: empty set, valid — they train
    objectness (every anchor background), as evaluation scores false positives on them."""
    lab = boxes([(100, 0, 0, 1, 1), (100, 5, 5, 1, 1), (300, 2, 2, 1, 1)])
    li = LabelIndex(lab, tolerance_us=40, frame_times=np.array([0, 100, 200, 300, 400]))
    assert li.times.tolist() == [0, 100, 200, 300, 400]
    assert li.nearest([0, 210, 390, 460]).tolist() == [0, 2, 4, -1]
    assert [li.targets(i).shape[0] for i in range(5)] == [0, 2, 0, 1, 0]
    assert li.boxes(3)["x"].tolist() == [2.0]
    # a simbench folder knows its label grid (meta label_hz): its empty frames become valid steps
    folder = write_toy_dataset(tmp_path / "ds", splits={"train": 1}, height=32, width=32, duration_us=200_000,
                               label_hz=30.0) / "speed_1x" / "train" / "seq_000"
    lab = np.load(folder / "labels.npy")
    np.save(folder / "labels.npy", lab[lab["t"] < 100_000])     # boxes only in the first 0.1 s
    seq = load_sequence(folder, format="simbench")
    steps = SequenceSteps(seq, DataConfig())
    late = (steps.t > 120_000) & (steps.t < 180_000)   # inside the 30 Hz grid (last frame 166,667 µs)
    assert late.any() and all(steps.valid(k, future=False) for k in np.flatnonzero(late))
    assert all(steps.obs_targets(k).shape == (0, 5) for k in np.flatnonzero(late))
    seq.close()


# ---------------------------------------------------------------------------------------------- mixed batching
@pytest.fixture(scope="module")
def toy_set(tmp_path_factory):
    root = write_toy_dataset(tmp_path_factory.mktemp("toy"), splits={"train": 3, "val": 1}, height=48, width=40,
                             duration_us=300_000)
    return SequenceSet(open_sequences(root, split="train"), DataConfig(pad_multiple=32))


def test_mixed_batch_shapes_and_is_first(toy_set):
    L, B = 4, 5
    b = MixedBatcher(toy_set, B, L, future=True, seed=0)
    assert (b.n_stream, b.n_random) == (3, 2)
    lens = [len(s) for s in toy_set.steps]
    prev = None
    for _ in range(7):
        bt = b.next_batch()
        assert bt.x.shape == (L, B, 20, 64, 64) and bt.x.dtype == torch.uint8
        assert bt.x[..., 48:, :].abs().sum() == 0 and bt.x[..., 40:].abs().sum() == 0  # zero padding
        assert bt.is_stream.tolist() == [True] * 3 + [False] * 2
        assert len(bt.fut_targets) == L and all(len(r) == B for r in bt.fut_targets)
        for r in range(B):
            sid, t = bt.seq_id[:, r].tolist(), bt.t_us[:, r].tolist()
            ks = [toy_set[i].t.tolist().index(tt) for i, tt in zip(sid, t)]
            if r < 3:  # stream: is_first exactly at step 0 of a sequence, consecutive steps otherwise
                assert bt.is_first[:, r].tolist() == [k == 0 for k in ks]
                for l in range(1, L):
                    assert ks[l] == ks[l - 1] + 1 or (ks[l] == 0 and ks[l - 1] == lens[sid[l - 1]] - 1)
                if prev is not None:  # continues where the previous batch stopped
                    pk, ps = prev[r]
                    assert ks[0] == pk + 1 or (ks[0] == 0 and pk == lens[ps] - 1)
            else:  # random clip: one sequence, L consecutive steps, is_first at the start, valid target at the end
                assert bt.is_first[:, r].tolist() == [True] + [False] * (L - 1)
                assert len(set(sid)) == 1 and ks == list(range(ks[0], ks[0] + L))
                assert bt.fut_valid[-1, r]
        prev = {r: ([toy_set[i].t.tolist().index(tt) for i, tt in zip(bt.seq_id[:, r].tolist(),
                                                                       bt.t_us[:, r].tolist())][-1],
                    bt.seq_id[-1, r].item()) for r in range(3)}


def test_batcher_state_dict_restores_exact_batches(toy_set):
    a = MixedBatcher(toy_set, 4, 3, seed=5)
    for _ in range(3):
        a.next_batch()
    sd = a.state_dict()
    ref = [a.next_batch() for _ in range(4)]
    b = MixedBatcher(toy_set, 4, 3, seed=5)
    b.load_state_dict(sd)
    for x, y in zip(ref, (b.next_batch() for _ in range(4))):
        assert torch.equal(x.x, y.x) and torch.equal(x.t_us, y.t_us) and torch.equal(x.is_first, y.is_first)
        assert all(torch.equal(p, q) for rp, rq in zip(x.fut_targets, y.fut_targets) for p, q in zip(rp, rq))
    other = MixedBatcher(toy_set, 4, 3, seed=6).next_batch()
    assert not torch.equal(other.t_us, MixedBatcher(toy_set, 4, 3, seed=5).next_batch().t_us)


def test_stream_batches_cover_every_step_once(toy_set):
    seen = []
    for bt in stream_batches(toy_set, 2, 4):
        for r in range(bt.batch_size):
            for l in range(bt.seq_len):
                if bt.seq_id[l, r] >= 0:
                    seen.append((int(bt.seq_id[l, r]), int(bt.t_us[l, r])))
                else:
                    assert not bt.fut_valid[l, r] and bt.x[l, r].sum() == 0
    expected = [(i, int(t)) for i, s in enumerate(toy_set.steps) for t in s.t]
    assert sorted(seen) == sorted(expected) and len(seen) == len(set(seen))


# ------------------------------------------------------------------------------------------------ augmentation
def test_flip_twice_is_identity():
    g = torch.Generator().manual_seed(0)
    x = torch.randint(0, 11, (3, 20, 24, 30), generator=g, dtype=torch.uint8)
    p = AugmentParams(flip=True)
    assert torch.equal(apply_to_frames(apply_to_frames(x, p), p), x) and not torch.equal(apply_to_frames(x, p), x)
    t = np.array([[1, 5.5, 7.0, 3.0, 4.0], [0, 20.0, 12.0, 6.0, 2.0]], np.float32)
    np.testing.assert_allclose(apply_to_targets(apply_to_targets(t, p, 24, 30), p, 24, 30), t)


def _nonzero_box(frame: torch.Tensor) -> tuple[int, int, int, int]:
    ys, xs = torch.nonzero(frame.sum(0), as_tuple=True)
    return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1


@pytest.mark.parametrize("params", [AugmentParams(flip=True), AugmentParams(zoom="in", factor=1.4, origin=(0.3, 0.7)),
                                    AugmentParams(zoom="out", factor=1.2, origin=(0.9, 0.1)),
                                    AugmentParams(flip=True, zoom="in", factor=1.25, origin=(0.5, 0.5)),
                                    AugmentParams(flip=True, zoom="in", factor=1.25, origin=(0.5, 0.5),
                                                  crop=(8, 16, 32, 32))])
def test_boxes_follow_the_histogram(params):
    H, W = 48, 64
    x = torch.zeros((20, H, W), dtype=torch.uint8)
    x[:, 20:36, 10:30] = 3  # filled box x 10..30, y 20..36
    t = np.array([[2, 20.0, 28.0, 20.0, 16.0]], np.float32)
    xa, ta = apply_to_frames(x, params), apply_to_targets(t, params, H, W)
    x1, y1, x2, y2 = _nonzero_box(xa)
    c, cx, cy, w, h = ta[0]
    assert c == 2
    np.testing.assert_allclose([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], [x1, y1, x2, y2], atol=1.0)


def test_augmentation_is_consistent_within_clips_and_follows_boxes():
    """Static filled square, labels = the square: in every augmented batch row and step, the non-zero region of
    the histogram and the target box agree (same draw for all L steps of a clip / a streamed sequence)."""
    H = W = 64
    rng = np.random.default_rng(0)
    n = 60_000
    ev = make_events(np.sort(rng.integers(0, 500_000, n)), rng.integers(16, 40, n), rng.integers(8, 28, n),
                     rng.integers(0, 2, n))
    lt = np.round(np.arange(30) * 1e6 / 60).astype(np.int64)
    lab = boxes([(t, 16.0, 8.0, 24.0, 20.0, 1, 0, 1.0) for t in lt])
    seqs = SequenceSet([mem_sequence(ev, lab, H, W, 500_000, f"s{i}") for i in range(2)],
                       DataConfig(augment=AugmentConfig(prob_hflip=0.5, zoom_prob=1.0, stream_zoom_prob=1.0)))
    b = MixedBatcher(seqs, 6, 3, future=False, seed=1)
    checked = flipped = 0
    for _ in range(3):
        bt = b.next_batch()
        for r in range(6):
            for l in range(3):
                if not bt.obs_valid[l, r] or bt.obs_targets[l][r].shape[0] == 0:
                    continue
                x1, y1, x2, y2 = _nonzero_box(bt.x[l, r])
                _, cx, cy, w, h = bt.obs_targets[l][r][0].tolist()
                assert abs(cx - w / 2 - x1) <= 1.0 and abs(cx + w / 2 - x2) <= 1.0, (r, l)
                assert abs(cy - h / 2 - y1) <= 1.0 and abs(cy + h / 2 - y2) <= 1.0, (r, l)
                checked += 1
                flipped += cx > W / 2
    assert checked > 30 and flipped > 0  # some rows were flipped (the square sits left of centre)


def test_sampling_is_seeded_and_respects_probabilities():
    cfg = AugmentConfig()
    draws = [sample_params(np.random.default_rng(s), cfg, stream=False) for s in range(400)]
    assert draws[:5] == [sample_params(np.random.default_rng(s), cfg, stream=False) for s in range(5)]
    flip = np.mean([d.flip for d in draws])
    zin = np.mean([d.zoom == "in" for d in draws])
    assert 0.4 < flip < 0.6 and 0.55 < zin < 0.75  # 0.5 and 0.8·8/10 = 0.64
    assert all(1.0 <= d.factor <= 1.5 for d in draws)
    st = [sample_params(np.random.default_rng(s), cfg, stream=True) for s in range(100)]
    assert all(d.zoom in ("none", "out") and d.factor <= 1.2 for d in st)
    assert sample_params(np.random.default_rng(0), dataclasses.replace(cfg, enabled=False), False).is_identity


def test_pad_to_multiple():
    x = torch.ones(2, 3, 33, 64)
    y = pad_to_multiple(x, 32)
    assert y.shape == (2, 3, 64, 64) and y[..., :33, :].sum() == x.sum() and y[..., 33:, :].sum() == 0


def test_open_sequences_layout_and_errors(tmp_path):
    write_toy_sequence(tmp_path / "speed_1x" / "train" / "a", height=16, width=16, duration_us=100_000)
    write_toy_sequence(tmp_path / "speed_2x" / "train" / "a", height=16, width=16, duration_us=100_000)
    assert len(open_sequences(tmp_path, split="train")) == 2
    assert len(open_sequences(tmp_path, split="train", speeds=["2"])) == 1
    with pytest.raises(InputError):
        open_sequences(tmp_path, split="train", speeds=["3"])
    with pytest.raises(InputError):
        open_sequences(tmp_path / "nope")
    with pytest.raises(InputError):
        open_sequences(tmp_path, format="nosuchformat")
    seqs = open_sequences(tmp_path, split="train")
    other = mem_sequence(make_events([], [], [], []), boxes([]), 8, 8)
    with pytest.raises(InputError):
        SequenceSet(seqs + [other], DataConfig())  # mixed sensor sizes


def test_one_histogram_cache_per_process_bounds_every_set(tmp_path):
    """`DataConfig.cache_mb` bounds a process's histograms: a training and a validation set share the process's
    cache (each under its own namespace, so their sequence 0 are different entries) and together stay within it."""
    root = write_toy_dataset(tmp_path / "ds", splits={"train": 2, "val": 2}, height=48, width=40, duration_us=300_000)
    one = 20 * 48 * 40                                   # bytes of one (20, H, W) uint8 histogram
    cfg = DataConfig(cache_mb=3 * one / 2**20)           # room for 3 histograms in all
    train = SequenceSet(open_sequences(root, split="train"), cfg)
    val = SequenceSet(open_sequences(root, split="val"), cfg)
    assert train.cache is val.cache and train[0].cache_ns != val[0].cache_ns
    a, b = train[0].histogram(1), val[0].histogram(1)
    assert train.cache.nbytes == 2 * one
    assert np.array_equal(train[0].histogram(1), a) and np.array_equal(val[0].histogram(1), b)
    assert not np.array_equal(a, b)                      # different sequences under the same (sequence, step)
    for k in range(2, 6):
        train[1].histogram(k)
        val[1].histogram(k)
    assert train.cache.nbytes <= 3 * one                 # one bound for both sets
    fresh = SequenceSet(open_sequences(root, split="val"), DataConfig(cache_mb=0))
    assert fresh.cache is None and np.array_equal(fresh[0].histogram(1), b)
