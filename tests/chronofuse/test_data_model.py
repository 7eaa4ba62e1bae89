"""Causality and sequence boundaries end to end: events on disk → chronofuse.data → model outputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from chronofuse.data import DataConfig, SequenceSet, SequenceSteps, step_times, stream_batches
from chronofuse.data.synthetic import toy_sequence, write_toy_sequence
from chronofuse.datasets import load_sequence
from chronofuse.inference import predict_sequence
from chronofuse.io import make_events, save_labels, write_events
from chronofuse.models import build_model

H = W = 64
DUR = 250_000


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = build_model("nano", "chronofuse", num_classes=3).eval()
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():  # make the fusion module non-trivial (it starts as the identity)
        for name, p in m.named_parameters():
            if name.startswith("fusion") and ".bn." in name:
                p.copy_(torch.rand(p.shape, generator=g) + 0.5)
    return m


def _pair(tmp_path, k: int):
    """Two sequences identical up to t_k, with every later event replaced."""
    ev, lab, meta = toy_sequence(H, W, duration_us=DUR, seed=4)
    tk = int(step_times(DUR, DataConfig())[k])
    rng = np.random.default_rng(2)
    n = int((ev["t"] > tk).sum()) + 300
    late = make_events(np.sort(rng.integers(tk + 1, DUR, n)), rng.integers(0, W, n), rng.integers(0, H, n),
                       rng.integers(0, 2, n))
    out = []
    for name, e in (("a", ev), ("b", np.concatenate([ev[ev["t"] <= tk], late]))):
        d = tmp_path / name
        d.mkdir()
        write_events(d / "events.h5", e, H, W, duration_us=DUR)
        save_labels(d / "labels.npy", lab)
        out.append(load_sequence(d))
    return out, tk


@torch.no_grad()
def _outputs(model, steps: SequenceSteps, n: int) -> list[torch.Tensor]:
    state, outs = None, []
    for k in range(n):
        o, state = model(torch.from_numpy(steps.histogram(k)).float()[None], state, torch.tensor([k == 0]))
        outs.append(o)
    return outs


def test_model_output_at_step_k_ignores_events_after_tk(tmp_path, model):
    k = 3
    (sa, sb), tk = _pair(tmp_path, k)
    cfg = DataConfig()
    oa = _outputs(model, SequenceSteps(sa, cfg), k + 2)
    ob = _outputs(model, SequenceSteps(sb, cfg), k + 2)
    for j in range(k + 1):
        assert torch.equal(oa[j], ob[j]), j
    assert not torch.equal(oa[k + 1], ob[k + 1])
    # the inference helper: predictions stamped t <= t_k are identical
    pa = predict_sequence(model, sa, cfg, conf_threshold=0.0)
    pb = predict_sequence(model, sb, cfg, conf_threshold=0.0)
    assert pa.size and np.array_equal(pa[pa["t"] <= tk], pb[pb["t"] <= tk])


@torch.no_grad()
def _stream(model, seqs: SequenceSet, reset: bool = True) -> dict[tuple[int, int], torch.Tensor]:
    state, res = None, {}
    for bt in stream_batches(seqs, 1, 4):
        for l in range(bt.seq_len):
            first = bt.is_first[l] if reset else torch.zeros(1, dtype=torch.bool)
            o, state = model(bt.x[l].float(), state, first)
            if bt.seq_id[l, 0] >= 0:
                res[(int(bt.seq_id[l, 0]), int(bt.t_us[l, 0]))] = o
    return res


def test_sequence_a_then_b_equals_b_alone(tmp_path, model):
    a = load_sequence(write_toy_sequence(tmp_path / "A", height=H, width=W, duration_us=300_000, seed=1))
    b = load_sequence(write_toy_sequence(tmp_path / "B", height=H, width=W, duration_us=300_000, seed=2))
    cfg = DataConfig(pad_multiple=64)
    both = _stream(model, SequenceSet([a, b], cfg))   # one row: A's 9 steps, then B (B starts mid-batch)
    alone = _stream(model, SequenceSet([b], cfg))
    b_both = {t: o for (i, t), o in both.items() if i == 1}
    b_alone = {t: o for (i, t), o in alone.items()}
    assert len(b_both) == len(b_alone) == 9 and len(both) == 18
    for t in b_alone:
        assert torch.equal(b_both[t], b_alone[t]), t
    # control: without the reset at B's first step, A leaks into B
    leak = {t: o for (i, t), o in _stream(model, SequenceSet([a, b], cfg), reset=False).items() if i == 1}
    assert not torch.equal(leak[min(leak)], b_alone[min(b_alone)])
