"""RVT interop without RVT installed: the committed RVT-layout fixture (`tests/fixtures/rvt/make_fixture.py`, made
with RVT's own code) reproduced by our imported model for both partition settings; bad checkpoints as one-line
errors; `chronofuse import-rvt`, `train --init` of an RVT checkpoint, partition_split_32 in checkpoints, and the
post-processing options (`--score`, `--max-det`, `--pre-nms-topk`)."""

from __future__ import annotations

import json
import pickle
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from chronofuse.cli import main as cli_main
from chronofuse.cli.import_rvt import import_rvt_checkpoint
from chronofuse.data.synthetic import write_toy_dataset
from chronofuse.datasets import find_sequences, load_sequence
from chronofuse.errors import InputError
from chronofuse.inference import load_checkpoint, predict_sequence
from chronofuse.models import build_model, from_rvt_state_dict, read_rvt_checkpoint, rvt_import, to_rvt_state_dict

from paths import FIXTURES

FIXTURE = FIXTURES / "rvt"
REDUCED = {"embed_dim": 8, "dim_head": 4}          # the fixture's width (make_fixture.py)
TOL = 1e-4                                          # relative; measured ≈ 7e-6


@pytest.fixture(scope="module")
def ref() -> dict[str, np.ndarray]:
    with np.load(FIXTURE / "rvt_outputs.npz") as d:
        return {k: d[k] for k in d}


@pytest.fixture(scope="module")
def rvt_sd() -> dict[str, torch.Tensor]:
    return read_rvt_checkpoint(FIXTURE / "rvt_reduced.ckpt")


def _raw(out: np.ndarray, model) -> np.ndarray:
    """Decoded head rows [cx, cy, w, h, p_obj, p_cls...] → RVT's raw head values (offsets, log sizes, logits):
    the part of the output that the network computes (the anchor grid adds nothing to compare)."""
    g = model.anchor_grid_for(torch.zeros(1, out.shape[-2], 1), image_size=(120, 184)).numpy()
    s = g[:, 2]
    r = np.empty(out.shape, np.float64)
    r[..., 0], r[..., 1] = out[..., 0] / s - g[:, 0], out[..., 1] / s - g[:, 1]
    r[..., 2], r[..., 3] = np.log(out[..., 2] / s), np.log(out[..., 3] / s)
    p = out[..., 4:].astype(np.float64)
    r[..., 4:] = np.log(p / (1 - p))
    return r


def _run(model, x: np.ndarray) -> np.ndarray:
    model.eval()
    state, outs = None, []
    with torch.no_grad():
        for k in range(x.shape[0]):
            o, state = model(torch.from_numpy(x[k]).float()[None], state)
            o = o[0].clone()
            o[:, 4:] = torch.sigmoid(o[:, 4:])
            outs.append(o.numpy())
    return np.stack(outs)


def _rel_err(model, ref: dict, split: int) -> float:
    want = _raw(ref[f"outputs_split{split}"], model)
    got = _raw(_run(model, ref["x"]), model)
    return float(np.abs(got - want).max() / np.abs(want).max())


@pytest.mark.parametrize("split", [1, 2])
def test_imported_model_reproduces_rvt(ref, rvt_sd, split):
    model = from_rvt_state_dict(rvt_sd, "tiny", partition_split_32=split, **REDUCED)
    assert model.num_classes == 2 and model.config.input_channels == 20 and model.variant == "rvt"
    p = model.encoder.partition_size(*model.padded_size(120, 184))
    assert tuple(p) == tuple(ref[f"partition_size_split{split}"])
    assert _rel_err(model, ref, split) < TOL
    # controls: the fixture tells the settings apart, and RVT's per-head qkv rows copied as they are do not fit
    assert _rel_err(from_rvt_state_dict(rvt_sd, "tiny", partition_split_32=3 - split, **REDUCED), ref, split) > 1e-2


def test_qkv_layout_matters(ref, rvt_sd, monkeypatch):
    monkeypatch.setattr(rvt_import, "qkv_permutation", lambda dim, dim_head: torch.arange(3 * dim))
    assert _rel_err(from_rvt_state_dict(rvt_sd, "tiny", partition_split_32=1, **REDUCED), ref, 1) > 1e-2


def test_state_dict_forms_and_export_round_trip(rvt_sd):
    lightning = torch.load(FIXTURE / "rvt_reduced.ckpt", weights_only=True)
    assert set(lightning["state_dict"]) == {"mdl." + k for k in rvt_sd}
    a = from_rvt_state_dict(lightning, "tiny", partition_split_32=1, **REDUCED).state_dict()
    b = from_rvt_state_dict(rvt_sd, "tiny", partition_split_32=1, **REDUCED).state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    model = from_rvt_state_dict(rvt_sd, "tiny", partition_split_32=1, **REDUCED)
    back = to_rvt_state_dict(model)
    assert set(back) == set(lightning["state_dict"])
    assert all(torch.equal(back[k], v.to(back[k].dtype)) for k, v in lightning["state_dict"].items())
    perm = rvt_import.qkv_permutation(8, 4)
    assert sorted(perm.tolist()) == list(range(24)) and not torch.equal(perm, torch.arange(24))


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_bad_state_dicts_are_one_line_errors(rvt_sd):
    extra = {**rvt_sd, "backbone.stages.0.mask_token": torch.zeros(1, 1, 1, 8)}
    with pytest.raises(InputError) as e:
        from_rvt_state_dict(extra, "tiny", **REDUCED)
    assert "unknown key 'backbone.stages.0.mask_token'" in _one_line(e)
    gone = "backbone.stages.2.att_blocks.0.att_grid.self_attn.qkv.bias"
    with pytest.raises(InputError) as e:
        from_rvt_state_dict({k: v for k, v in rvt_sd.items() if k != gone}, "tiny", **REDUCED)
    assert f"missing key '{gone}'" in _one_line(e)
    with pytest.raises(InputError) as e:
        from_rvt_state_dict(rvt_sd, "tiny")              # the reduced width fits no preset
    msg = _one_line(e)
    assert "backbone.stages.0.downsample_cf2cl.conv.weight has shape (8, 20, 7, 7)" in msg
    assert "(32, 20, 7, 7)" in msg and "fits no size preset" in msg
    tiny = to_rvt_state_dict(build_model("tiny", "rvt", num_classes=3))
    with pytest.raises(InputError) as e:
        from_rvt_state_dict(tiny, "small")
    assert "fits size tiny" in _one_line(e)
    with pytest.raises(InputError, match="not a named tensor"):
        from_rvt_state_dict({"state_dict": {"mdl.fpn.x": 3}}, "tiny")


def test_reading_files(tmp_path):
    # metadata whose classes are not importable here (as omegaconf objects in some Lightning checkpoints)
    mod = types.ModuleType("rvt_meta_only_here")

    class Meta:
        def __init__(self) -> None:
            self.cfg = {"lr": 2e-4}

    Meta.__module__, Meta.__qualname__ = "rvt_meta_only_here", "Meta"
    mod.Meta = Meta
    sys.modules["rvt_meta_only_here"] = mod
    sd = to_rvt_state_dict(build_model("nano", "rvt", num_classes=2))
    path = tmp_path / "lightning.ckpt"
    try:
        torch.save({"state_dict": sd, "hyper_parameters": Meta(), "epoch": 3}, path)
    finally:
        del sys.modules["rvt_meta_only_here"]
    got = read_rvt_checkpoint(path)
    assert len(got) == len(sd) and all(torch.equal(got[k[4:]], v) for k, v in sd.items())
    with pytest.raises(pickle.UnpicklingError):       # what the safe path refuses, so the fallback was exercised
        torch.load(path, weights_only=True)
    torch.save({"weights": torch.zeros(2)}, tmp_path / "foreign.pt")
    with pytest.raises(InputError, match="not an RVT checkpoint"):
        read_rvt_checkpoint(tmp_path / "foreign.pt")
    with pytest.raises(InputError, match="not found"):
        read_rvt_checkpoint(tmp_path / "missing.ckpt")


def test_import_rvt_cli_round_trip(tmp_path, capsys, ref):
    src = tmp_path / "rvt-t.ckpt"
    rvt_model = build_model("tiny", "rvt", num_classes=2)
    torch.save({"state_dict": to_rvt_state_dict(rvt_model), "epoch": 0}, src)
    out = tmp_path / "imported.pt"
    assert cli_main(["import-rvt", str(src), "--size", "tiny", "--partition-split", "1", "--out", str(out)]) == 0
    assert "partition_split_32 1" in capsys.readouterr().out
    model, cfg = load_checkpoint(out)
    assert model.config.partition_split_32 == 1 and cfg.partition_split_32 == 1 and model.num_classes == 2
    assert cfg.data.window_us == cfg.data.stride_us == 50_000 and cfg.size == "tiny" and cfg.variant == "rvt"
    direct = from_rvt_state_dict(torch.load(src, weights_only=True), "tiny", partition_split_32=1)
    assert all(torch.equal(v, direct.state_dict()[k]) for k, v in model.state_dict().items())
    assert load_checkpoint(out, partition_split_32=2)[0].config.partition_split_32 == 2
    # the reduced fixture through the same writer: the checkpoint carries its full model config
    red = tmp_path / "reduced.pt"
    import_rvt_checkpoint(FIXTURE / "rvt_reduced.ckpt", red, "tiny", partition_split_32=2, overrides=REDUCED)
    m2, _ = load_checkpoint(red)
    assert m2.config.embed_dim == 8 and _rel_err(m2, ref, 2) < TOL
    # a width that fits no size: exit 2, one line naming the tensor; nothing written
    bad_out = tmp_path / "bad.pt"
    assert cli_main(["import-rvt", str(FIXTURE / "rvt_reduced.ckpt"), "--size", "tiny", "--out", str(bad_out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "downsample_cf2cl.conv.weight" in err and not bad_out.exists()


def test_old_checkpoints_default_to_split_2(tmp_path):
    from chronofuse.checkpoint import read_checkpoint, save_checkpoint

    red = tmp_path / "reduced.pt"
    import_rvt_checkpoint(FIXTURE / "rvt_reduced.ckpt", red, "tiny", partition_split_32=1, overrides=REDUCED)
    nano = build_model("nano", "rvt", num_classes=2)
    ck = read_checkpoint(red)
    tc = dict(ck["train_config"])
    tc.pop("partition_split_32")
    tc["size"] = "nano"
    old = tmp_path / "old.pt"
    save_checkpoint(old, {"step": 0, "train_config": tc, "model": nano.state_dict(),
                          "model_info": {"size": "nano", "variant": "rvt", "num_classes": 2}})
    m, cfg = load_checkpoint(old)
    assert m.config.partition_split_32 == 2 and cfg.partition_split_32 == 2
    assert load_checkpoint(old, partition_split_32=1)[0].config.partition_split_32 == 1


@pytest.fixture(scope="module")
def toy(tmp_path_factory) -> Path:
    return write_toy_dataset(tmp_path_factory.mktemp("toy"), splits={"train": 1, "test": 1}, height=64, width=64,
                             duration_us=250_000)


def test_train_init_from_rvt_checkpoint(toy, tmp_path, capsys):
    rvt_model = build_model("tiny", "rvt", num_classes=3)
    src = tmp_path / "rvt-t.ckpt"
    torch.save({"state_dict": to_rvt_state_dict(rvt_model)}, src)
    out = tmp_path / "cf"
    rc = cli_main(["train", "--data", str(toy), "--variant", "chronofuse", "--size", "tiny", "--init", str(src),
                   "--partition-split", "1", "--steps", "2", "--batch-size", "1", "--seq-len", "2",
                   "--lr", "1e-12", "--val-split", "none", "--threads", "1", "--no-progress", "--out", str(out)])
    assert rc == 0
    err = capsys.readouterr().err
    assert f"--init {src} (rvt): loaded {len(rvt_model.state_dict())} tensors, skipped 0" in err
    model, cfg = load_checkpoint(out / "last.pt")
    assert model.config.partition_split_32 == 1 and cfg.partition_split_32 == 1
    cf, ref_sd = model.state_dict(), rvt_model.state_dict()
    enc = [k for k in ref_sd if k.startswith(("encoder", "head")) and ref_sd[k].is_floating_point()
           and "running" not in k]
    assert all(torch.allclose(cf[k], ref_sd[k], atol=1e-8) for k in enc)
    assert all(float(cf[k].abs().max()) < 1e-6 for k in cf if k.startswith("fusion") and ".bn.weight" in k)


def test_postprocess_score_modes_and_cap():
    model = build_model("nano", "rvt", num_classes=2)
    n = 300
    gen = torch.Generator().manual_seed(0)
    out = torch.zeros(1, n, 7)
    out[0, :, 0] = torch.arange(n) * 20.0 + 5      # disjoint boxes: NMS removes none
    out[0, :, 1] = 5.0
    out[0, :, 2:4] = 8.0
    out[0, :, 4:] = torch.randn(n, 3, generator=gen) * 2
    a = model.postprocess(out, conf_threshold=0.0, max_det=None, pre_nms_topk=None)[0]
    c = model.postprocess(out, conf_threshold=0.0, max_det=None, pre_nms_topk=None, score="cls")[0]
    assert a.shape == c.shape == (n, 6) and torch.equal(a[:, :4], c[:, :4]) and torch.equal(a[:, 5], c[:, 5])
    p = torch.sigmoid(out[0])
    rank = p[:, 4] * p[:, 5:].max(dim=1).values
    order = torch.argsort(rank, descending=True, stable=True)
    assert torch.allclose(a[:, 4], rank[order]) and torch.allclose(c[:, 4], p[order, 5:].max(dim=1).values)
    assert model.postprocess(out, conf_threshold=0.0)[0].shape[0] == 100      # the default cap
    assert torch.equal(model.postprocess(out, conf_threshold=0.0, max_det=7)[0], a[:7])
    top = model.postprocess(out, conf_threshold=0.0, max_det=None, pre_nms_topk=10)[0]
    assert torch.equal(top, a[:10])
    with pytest.raises(ValueError, match="score"):
        model.postprocess(out, score="obj")


def test_eval_cli_score_and_cap(toy, tmp_path, capsys):
    ckpt = tmp_path / "red.pt"
    import_rvt_checkpoint(FIXTURE / "rvt_reduced.ckpt", ckpt, "tiny", partition_split_32=1, overrides=REDUCED)
    runs = {}
    for name, score, cap in (("objcls", "obj-cls", "none"), ("cls", "cls", "none"), ("capped", "obj-cls", "5")):
        out, pred = tmp_path / f"{name}.json", tmp_path / f"{name}.npz"
        rc = cli_main(["eval", "--data", str(toy), "--ckpt", str(ckpt), "--device", "cpu", "--horizon-ms", "0",
                       "--conf-threshold", "0.0", "--score", score, "--max-det", cap, "--pre-nms-topk", "none",
                       "--motion-groups", "0", "--save-predictions", str(pred), "--out", str(out)])
        assert rc == 0
        with np.load(pred) as z:
            key = next(k for k in z.files if not k.startswith(("step_times", "runtime_us")))
            runs[name] = (json.loads(out.read_text())["command"], z[key])
    (ca, a), (cc, c), (ck, k) = runs["objcls"], runs["cls"], runs["capped"]
    assert (ca["score"], ca["max_det"], cc["score"], ck["max_det"]) == ("obj-cls", None, "cls", 5)
    # same detections in the same order; the score column is max σ(cls) >= σ(obj)·max σ(cls)
    for f in ("t", "x", "y", "w", "h", "class_id"):
        assert np.array_equal(a[f], c[f]), f
    assert (c["class_confidence"] >= a["class_confidence"]).all()
    assert (c["class_confidence"] > a["class_confidence"]).any()
    counts = lambda p: np.unique(p["t"], return_counts=True)[1]  # noqa: E731
    assert counts(k).max() == 5 and counts(a).max() > 5
    with pytest.raises(SystemExit) as e:
        cli_main(["eval", "--data", str(toy), "--ckpt", str(ckpt), "--max-det", "0", "--out", str(tmp_path / "x.json")])
    assert e.value.code == 2
    assert "--max-det" in capsys.readouterr().err
    assert cli_main(["eval", "--data", str(toy), "--predictions", str(tmp_path / "cls.npz"), "--score", "cls",
                     "--out", str(tmp_path / "y.json")]) == 2
    assert "apply to --ckpt only" in capsys.readouterr().err
    seq = load_sequence(find_sequences(toy / "speed_1x" / "test")[0])
    model, cfg = load_checkpoint(ckpt)
    few = predict_sequence(model, seq, cfg.data, conf_threshold=0.0, max_det=3)
    assert counts(few).max() == 3


def test_latency_accepts_partition_split(toy, tmp_path, capsys):
    ckpt = tmp_path / "red.pt"
    import_rvt_checkpoint(FIXTURE / "rvt_reduced.ckpt", ckpt, "tiny", partition_split_32=2, overrides=REDUCED)
    out = tmp_path / "lat.json"
    assert cli_main(["latency", "--ckpt", str(ckpt), "--data", str(toy), "--device", "cpu", "--steps", "2",
                     "--warmup", "0", "--partition-split", "1", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["partition_split_32"] == 1


def test_eval_on_rvt_preprocessed_layout(tmp_path, tiny_sequence, capsys):
    """`eval --format rvt`: RVT's stored histograms are the model's input (the layout has no events)."""
    from chronofuse.data.config import DataConfig
    from chronofuse.data.windows import SequenceSteps
    from simbench.cli import main as simbench_main

    src = tmp_path / "ds"
    tiny_sequence(src / "speed_1x" / "test" / "seq_0000", seed=5, n_events=4000, duration_us=600_000,
                  label_hz=60.0)
    rvt_root = tmp_path / "rvt"
    assert simbench_main(["export", str(src), str(rvt_root), "--format", "rvt"]) == 0
    ckpt = tmp_path / "red.pt"
    import_rvt_checkpoint(FIXTURE / "rvt_reduced.ckpt", ckpt, "tiny", partition_split_32=1, overrides=REDUCED)
    out = tmp_path / "r.json"
    rc = cli_main(["eval", "--data", str(rvt_root), "--format", "rvt", "--split", "test", "--ckpt", str(ckpt),
                   "--device", "cpu", "--horizon-ms", "0", "--score", "cls", "--max-det", "none",
                   "--pre-nms-topk", "none", "--motion-groups", "0", "--out", str(out)])
    assert rc == 0 and "sAP" in json.loads(out.read_text())
    seq = load_sequence(find_sequences(rvt_root / "test", format="rvt")[0], format="rvt")
    steps = SequenceSteps(seq, load_checkpoint(ckpt)[1].data)
    assert len(steps) > 5 and all(np.array_equal(steps.histogram(k), seq.histogram_at(int(steps.t[k])))
                                  for k in range(len(steps)))
    assert steps.histogram(3).sum() > 0
    with pytest.raises(InputError, match="stored histograms cover 50000 µs in 10 bins"):
        SequenceSteps(seq, DataConfig(window_us=33_333)).histogram(0)
    capsys.readouterr()
