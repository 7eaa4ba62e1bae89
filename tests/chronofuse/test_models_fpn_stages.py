"""`ModelConfig.fpn_in_stages` (1, 2, 3): the PAFPN over stages 1–3, a head at strides 4/8/16 px; the default
(2, 3, 4) model and old configs unchanged; bad tuples and RVT interop refused in one line."""

from __future__ import annotations

import argparse

import pytest
import torch

from chronofuse.checkpoint import read_checkpoint, save_checkpoint
from chronofuse.cli import main as cli_main
from chronofuse.data.synthetic import write_toy_dataset
from chronofuse.errors import InputError
from chronofuse.inference import load_checkpoint
from chronofuse.models import Detector, ModelConfig, build_model, from_rvt_state_dict, get_config, to_rvt_state_dict
from chronofuse.padding import pad_to_multiple
from chronofuse.runconfig import TrainConfig
from chronofuse.train import train

FINE = (1, 2, 3)


def _seq(steps: int, b: int = 1, h: int = 64, w: int = 64) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return [torch.randint(0, 6, (b, 20, h, w), generator=g).float() for _ in range(steps)]


def _anchors(h: int, w: int, strides: tuple[int, ...]) -> int:
    return sum((h // s) * (w // s) for s in strides)


@pytest.mark.parametrize("variant", ["rvt", "chronofuse"])
def test_fine_head_runs_two_steps_with_levels_at_strides_4_8_16(variant):
    torch.manual_seed(0)
    m = build_model("nano", variant, fpn_in_stages=FINE).eval()
    assert m.level_strides == (4, 8, 16) and m.level_channels == (16, 32, 64)
    assert len(m.encoder.stages) == 3                       # stage 4 (stride 32) is read by no level: not built
    state = None
    with torch.no_grad():
        for x in _seq(2):
            out, state = m(x, state)
    assert out.shape == (1, 16 * 16 + 8 * 8 + 4 * 4, 8) == (1, _anchors(64, 64, (4, 8, 16)), 8)
    assert m.num_anchors(64, 64) == 336 and torch.isfinite(out).all()
    assert [tuple(h.shape[1:]) for h, _ in state.lstm] == [(16, 16, 16), (32, 8, 8), (64, 4, 4)]
    if m.uses_fusion:
        assert [tuple(f.shape[1:]) for f in state.cache] == m.level_shapes(64, 64) == [(16, 16, 16), (32, 8, 8),
                                                                                      (64, 4, 4)]
        assert m.fusion_cache_numel(64, 64) == state.cache_numel() == 16 * 256 + 32 * 64 + 64 * 16
    # the first anchor is stride-4 cell (0, 0): its centre decodes within a few strides of (2, 2) px
    assert (out[0, 0, :2] - 2).abs().max() < 4 * 4


def test_fine_head_pads_and_partitions_as_the_default():
    """Input multiple 64 px either way; stages 1–3 attend over the same partitions; padding is bottom/right."""
    fine, default = build_model("nano", "rvt", fpn_in_stages=FINE).eval(), build_model("nano", "rvt")
    assert fine.input_size_multiple == default.input_size_multiple == 64
    assert fine.padded_size(72, 100) == (128, 128)
    assert fine.encoder.partition_size(128, 192) == default.encoder.partition_size(128, 192) == (2, 3)
    x = _seq(1, h=72, w=100)[0]
    with torch.no_grad():
        out, _ = fine(x)
        out2, _ = fine(pad_to_multiple(x, 64))
    assert out.shape[1] == _anchors(128, 128, (4, 8, 16)) and torch.equal(out, out2)


def test_fine_head_trains_one_step_with_simota():
    """Loss on toy targets, backward, an AdamW step: every parameter gets a gradient (DDP without
    find_unused_parameters) and the anchor grid has the three strides in output order."""
    torch.manual_seed(0)
    m = build_model("nano", "chronofuse", fpn_in_stages=FINE).train()
    opt = torch.optim.AdamW(m.parameters(), lr=1e-3)
    xs = _seq(2, b=2)
    tg = [torch.tensor([[1.0, 30.0, 30.0, 6.0, 5.0], [0.0, 12.0, 40.0, 10.0, 8.0]]), torch.zeros(0, 5)]
    state, loss = None, 0.0
    for x in xs:
        out, state = m(x, state)
        lk, parts = m.loss(out, tg)
        loss = loss + lk
    grid = m.anchor_grid_for(out)
    assert grid[:, 2].tolist() == [4.0] * 256 + [8.0] * 64 + [16.0] * 16
    assert torch.isfinite(loss) and parts["num_fg"] > 0
    loss.backward()
    missing = [n for n, p in m.named_parameters() if p.grad is None]
    assert not missing, missing
    before = [p.detach().clone() for p in m.parameters()]
    opt.step()
    assert any(not torch.equal(a, p) for a, p in zip(before, m.parameters()))


def test_old_configs_give_the_default_model_bit_identically():
    """A model config without the field (or with [2, 3, 4], as `to_dict` writes it) and a train config without it
    build the default model: same parameters under the same seed, same outputs."""
    default = get_config("nano", 3)
    d = default.to_dict()
    assert d["fpn_in_stages"] == [2, 3, 4]
    old = {k: v for k, v in d.items() if k != "fpn_in_stages"}
    assert ModelConfig.from_dict(old) == ModelConfig.from_dict(d) == default
    assert ModelConfig.from_dict(d).fpn_in_stages == (2, 3, 4)
    torch.manual_seed(0)
    ref = build_model("nano", "chronofuse").eval()
    torch.manual_seed(0)
    again = Detector(ModelConfig.from_dict(old), variant="chronofuse", size="nano").eval()
    assert len(again.encoder.stages) == 4 and again.level_strides == (8, 16, 32)
    sa, sb = ref.state_dict(), again.state_dict()
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    x = _seq(1)[0]
    with torch.no_grad():
        assert torch.equal(ref(x)[0], again(x)[0])
    cfg = {k: v for k, v in TrainConfig(data_dir="d").to_dict().items() if k != "fpn_in_stages"}
    back = TrainConfig.from_dict(cfg)
    assert back.fpn_in_stages == (2, 3, 4) and "fpn_in_stages" not in back.model_overrides()
    fine = TrainConfig.from_dict({**cfg, "fpn_in_stages": [1, 2, 3]})          # a JSON round trip (config.json)
    assert fine.fpn_in_stages == FINE and fine.model_overrides()["fpn_in_stages"] == FINE


def test_save_load_round_trip_rebuilds_the_fine_head(tmp_path):
    """One training step through `chronofuse.train` (config and model config in the checkpoint), then
    `load_checkpoint`; a checkpoint without a model config rebuilds it from the train config."""
    data = write_toy_dataset(tmp_path / "d", splits={"train": 1}, height=64, width=64, duration_us=200_000)
    cfg = TrainConfig(data_dir=str(data), val_split=None, variant="rvt", steps=1, batch_size=1, seq_len=2,
                      ckpt_every=1, log_every=1, threads=1, fpn_in_stages=FINE)
    train(cfg, tmp_path / "run", progress=False)
    ckpt = read_checkpoint(tmp_path / "run" / "last.pt")
    assert ckpt["model_info"]["config"]["fpn_in_stages"] == [1, 2, 3]
    model, tcfg = load_checkpoint(tmp_path / "run" / "last.pt")
    assert tcfg.fpn_in_stages == FINE and model.config.fpn_in_stages == FINE and model.level_strides == (4, 8, 16)
    sd = model.state_dict()
    assert all(torch.equal(sd[k], v) for k, v in ckpt["model"].items()) and sd.keys() == ckpt["model"].keys()
    x = _seq(1)[0]
    with torch.no_grad():
        ref = model(x)[0]
    del ckpt["model_info"]["config"]                     # an older file: size preset + the train config's overrides
    save_checkpoint(tmp_path / "old.pt", ckpt)
    old, _ = load_checkpoint(tmp_path / "old.pt")
    assert old.config.fpn_in_stages == FINE
    with torch.no_grad():
        assert torch.equal(old(x)[0], ref)


@pytest.mark.parametrize("bad", [(1, 2, 4), (3, 4, 5), (2, 3), (1.0, 2.0, 3.0), "123"])
def test_other_stage_tuples_are_one_line_errors(bad):
    with pytest.raises(ValueError, match="fpn_in_stages must be one of") as e:
        get_config("nano", fpn_in_stages=bad)
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match="fpn_in_stages must be one of") as e:
        TrainConfig(data_dir="d", fpn_in_stages=bad).validate()
    assert "\n" not in str(e.value)


def test_train_cli_flag(tmp_path, capsys):
    from chronofuse.cli.train import add_arguments, config_from_args
    p = argparse.ArgumentParser()
    add_arguments(p)
    assert config_from_args(p.parse_args(["--data", "d", "--out", "o"])).fpn_in_stages == (2, 3, 4)
    assert config_from_args(p.parse_args(["--data", "d", "--out", "o", "--fpn-stages", "1", "2", "3"])
                            ).fpn_in_stages == FINE
    assert cli_main(["train", "--data", str(tmp_path), "--fpn-stages", "1", "2", "4", "--out", str(tmp_path / "r"),
                     "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "fpn_in_stages must be one of" in err and len(err.splitlines()) == 1 and not (tmp_path / "r").exists()


def test_rvt_interop_refuses_the_fine_head():
    """RVT's PAFPN reads stages 2–4: import with another pyramid and export of such a model are InputErrors."""
    torch.manual_seed(0)
    rvt_sd = to_rvt_state_dict(build_model("nano", "rvt", num_classes=2))
    assert from_rvt_state_dict(rvt_sd, "nano").level_strides == (8, 16, 32)
    with pytest.raises(InputError, match="has no RVT counterpart"):
        from_rvt_state_dict(rvt_sd, "nano", fpn_in_stages=FINE)
    with pytest.raises(InputError, match="has no RVT counterpart"):
        to_rvt_state_dict(build_model("nano", "rvt", fpn_in_stages=FINE))
