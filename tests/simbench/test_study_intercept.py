"""The ``intercept`` preset of the study: rollout data, the four main models and the ego-stabilised ChronoFuse from
the main study's shipped RVT weights, checkpoints named for ``intercept-bench --ckpt-dir``; end to end at toy size
(``intercept-toy``)."""

import dataclasses
import json
from pathlib import Path

import pytest
from study import run_toy_study

from chronofuse.errors import InputError
from simbench.cli import main
from simbench.study.presets import INTERCEPT_CKPT_NAMES, INTERCEPT_MODELS, RolloutSpec, get_preset


def test_intercept_preset_trains_the_bench_models_on_rollouts():
    from simbench.envs.bench import LEARNED
    from simbench.envs.ego_labels import FUTURE_LABELS
    from simbench.study.models import jobs_for, models_of, train_config
    from simbench.study.runner import _Run

    p = get_preset("intercept")
    assert p.source == "rollouts" and p.scene == "intercept" and p.resolution == "384x288"
    assert [m.label for m in models_of(p)] == ["RVT_1x", "ChronoFuse_1x", "RVT_Mix", "ChronoFuse_Mix",
                                               "ChronoFuse-stab_1x"]
    # every learned agent of the bench finds its checkpoint among the preset's
    assert {f"{LEARNED[a]}.pt" for a in LEARNED} <= {p.ckpt_file(m) for m in INTERCEPT_MODELS} \
        == set(INTERCEPT_CKPT_NAMES.values())
    jobs = jobs_for(p, models_of(p))
    assert [j.spec.name for j in jobs if j.init is None] == ["rvt_pretrain", "rvt_pretrain_mix"]
    assert sorted(j.spec.name for j in jobs if j.init is not None) == sorted(INTERCEPT_MODELS)
    # only the ego-stabilised model trains on the rollouts' future-labels files, from the 1× initialisation
    cfgs = {j.spec.name: train_config(p, j.spec, Path("d"), j.steps) for j in jobs}
    assert {n for n, c in cfgs.items() if c.data.future_labels} == {"chronofuse-stab_1x"}
    assert cfgs["chronofuse-stab_1x"].data.future_labels_file == "future_labels_33333.npy" == \
        FUTURE_LABELS.format(horizon_us=33333)
    assert next(j for j in jobs if j.spec.name == "chronofuse-stab_1x").init.name == "rvt_pretrain"
    # ... and is not scored: the study's ground truth is in the camera of t_k + Δ, its boxes in that of t_k
    rows = {r.key for r in _Run(p, [1.0], Path("."), Path("."), False, False, Path(".")).rows}
    assert rows == set(INTERCEPT_MODELS) - {"chronofuse-stab_1x"} | {"rvt_1x@0", "rvt_1x+cv", "rvt_1x+kalman",
                                                                   "rvt_mix+kalman"}
    # the main study keeps all its models and default names, and cannot train the stabilised one (no such files)
    full = get_preset("full")
    assert len(models_of(full)) == 6 and full.ckpt_file("rvt_1x") == "rvt_1x.pt"
    with pytest.raises(InputError, match="future-labels files"):
        models_of(dataclasses.replace(full, models=("rvt_1x", "chronofuse-stab_1x")))
    with pytest.raises(InputError, match="unknown model"):
        models_of(dataclasses.replace(full, models=("rvt_2x",)))


def test_intercept_runs_train_on_crops_and_the_other_presets_on_whole_frames():
    """The preset's crop and fixed attention partition reach every run's TrainConfig, the crop fits the frames and
    the model's input multiple, both name the runs folder; the other presets keep whole frames, RVT's partition rule
    and their runs folder names."""
    from chronofuse.data.batching import check_crop
    from chronofuse.models import build_model
    from simbench.study.models import jobs_for, models_of, runs_dirname, train_config

    for name, crop in (("intercept", (192, 192)), ("intercept-toy", (128, 128)), ("full", None), ("gpu", None)):
        p = get_preset(name)
        cfgs = [train_config(p, j.spec, Path("d"), j.steps) for j in jobs_for(p, models_of(p))]
        assert {c.train_crop for c in cfgs} == {crop}, name
        assert {c.partition_size for c in cfgs} == {None if crop is None else (2, 2)}, name
        if crop is not None:
            assert runs_dirname(p).endswith(f"-c{crop[1]}x{crop[0]}-p2x2")
            w, h = (int(v) for v in p.resolution.split("x"))
            assert check_crop(crop, h, w, build_model(p.size, "rvt", num_classes=3).input_size_multiple) == crop
    for name in ("full", "gpu"):
        assert runs_dirname(get_preset(name)) == f"runs-{get_preset(name).digest('train')}"
    with pytest.raises(InputError, match="does not fit"):
        get_preset("intercept", train_crop="448x192")
    # a crop the model would have to pad fails when the preset is made, not after the rollouts are recorded
    with pytest.raises(InputError, match="multiples of 64 px"):
        get_preset("intercept", train_crop="160x160")
    with pytest.raises(InputError, match="multiples of 160 px"):
        get_preset("intercept", partition_size=(5, 1))  # 32 · lcm(5, 1)


def test_rollout_datasets_are_named_by_what_makes_them(monkeypatch):
    from simbench.envs import intercept_scenario
    from simbench.study.datasets import rollout_config

    p = get_preset("intercept")
    tr, te = rollout_config(p, "train", (1.0, 2.0, 3.0, 4.0)), rollout_config(p, "test", (1.0,))
    assert (tr.width, tr.height, tr.horizon_us, tr.episodes) == (384, 288, 33333, p.train_data.sequences)
    assert tr.seed != te.seed and te.splits == (0.0, 0.0, 1.0)
    assert p.digest("train") != p.digest("test")
    assert dataclasses.replace(p, rollout=RolloutSpec(noise=0.1)).digest("train") != p.digest("train")
    before = p.digest("train")
    d = intercept_scenario.InterceptScenario().to_dict()
    monkeypatch.setattr(intercept_scenario.InterceptScenario, "to_dict", lambda self: {**d, "p_jink": 0.5})
    assert p.digest("train") != before                      # a retuned scenario is other data
    full = get_preset("full")                                # generated data: the rollout fields do not enter
    assert dataclasses.replace(full, rollout=RolloutSpec(noise=0.1)).digest("train") == full.digest("train")


def test_a_study_checkpoint_initialises_a_detector_at_the_intercept_resolution():
    """RVT has no position bias: every tensor of the main study's 192x128 checkpoint loads into a 384x288 model
    (the fusion module of ChronoFuse stays fresh), which then runs at 384x288."""
    import torch

    from chronofuse.models import build_model
    from chronofuse.train.checkpoint import load_matching_weights, read_init_weights
    from simbench.study.models import PRETRAIN_1X, PRETRAIN_MIX, pretrain_init
    from simbench.study.runner import DEFAULT_CHECKPOINTS

    p = get_preset("intercept")
    path = pretrain_init(p, PRETRAIN_1X)
    assert path == DEFAULT_CHECKPOINTS / "rvt_1x-lens30.pt"
    assert pretrain_init(p, PRETRAIN_MIX).name == "rvt_mix-lens30.pt"
    rvt, fused = build_model(p.size, "rvt", num_classes=3), build_model(p.size, "chronofuse", num_classes=3)
    weights, kind = read_init_weights(str(path), rvt.config.dim_head)
    assert kind == "chronofuse" and load_matching_weights(rvt, weights) == (len(weights), 0, 0)
    n_ok, n_skip, n_fresh = load_matching_weights(fused, weights)
    assert n_ok == len(weights) and n_skip == 0 and n_fresh > 0
    with torch.no_grad():
        out = rvt.float().eval()(torch.zeros(1, 20, 288, 384), None, torch.tensor([True]))
    assert out is not None
    with pytest.raises(InputError, match="initialisation"):
        pretrain_init(dataclasses.replace(p, pretrain_init_1x="missing.pt"), PRETRAIN_1X)


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    return run_toy_study(tmp_path_factory.mktemp("intercept-study"), "intercept-toy")


@pytest.mark.slow
def test_toy_run_records_rollout_data_models_and_bench_names(toy_run, tmp_path):
    from simbench.envs.rollouts import GENERATOR_NAME
    from simbench.study.models import sha256
    from simbench.study.runner import DEFAULT_CHECKPOINTS

    rc, out, data = toy_run
    assert rc == 0
    r = json.loads((out / "results.json").read_text())
    assert r["meta"]["source"] == "rollouts" and r["preset"]["models"] == list(INTERCEPT_MODELS)
    assert set(r["checkpoints"]) == set(INTERCEPT_MODELS)
    assert "chronofuse-stab_1x" not in r["rows"] and "ChronoFuse-stab" not in (out / "table.md").read_text()
    for model, name in INTERCEPT_CKPT_NAMES.items():
        assert r["checkpoints"][model]["path"] == f"checkpoints/{name}"
        assert (out / "checkpoints" / name).stat().st_size < 5 * 2**20
    for part in ("train", "test"):
        rec = json.loads((data / r["datasets"][part]["path"] / "dataset.json").read_text())
        assert rec["generator"]["name"] == GENERATOR_NAME and rec["complete"]
        assert any((data / r["datasets"][part]["path"]).rglob("states.npy"))
    assert r["datasets"]["test"]["sequences_per_speed"] == 1
    assert r["rows"]["rvt_1x"]["1.0"]["n_gt"] > 0                     # the target is labelled at 256x192
    for key in ("rvt_1x", "rvt_1x@0", "chronofuse_1x", "chronofuse_mix", "rvt_mix+kalman"):
        assert set(r["rows"][key]) == {"1.0", "2.0"} and r["rows"][key]["1.0"]["n_images"] > 0
        assert set(r["uncertainty"]["rows"][key]) == {"1.0", "2.0", "avg"}
    assert not any(k.endswith("@no-past") or k.startswith(("ft-only", "chronofuse-nores")) for k in r["rows"])
    for run, shipped in (("rvt_pretrain", "rvt_1x-lens30.pt"), ("rvt_pretrain_mix", "rvt_mix-lens30.pt")):
        assert r["initialisations"][run] == {"from": shipped, "sha256": sha256(DEFAULT_CHECKPOINTS / shipped),
                                             "folder": "simbench.resources.checkpoints_dir()"}
    text = (out / "table.md").read_text()
    assert "pursuit rollouts" in text and "ChronoFuse_Mix" in text and "FT-only" not in text
    assert "episodes of at most" in (out / "data.md").read_text()
    # intercept-bench finds and runs every learned agent's checkpoint by name
    bench = tmp_path / "bench"
    assert main(["intercept-bench", "--episodes", "1", "--speeds", "1", "--agents", "rvt", "chronofuse",
                 "chronofuse-mix", "chronofuse-stab", "--ckpt-dir", str(out / "checkpoints"), "--resolution",
                 "256x192", "--duration", "0.2", "--out", str(bench)]) == 0
    rows = json.loads((bench / "results.json").read_text())["rows"]
    assert {row["agent"] for row in rows} == {"rvt", "chronofuse", "chronofuse-mix", "chronofuse-stab"}


@pytest.mark.slow
def test_toy_run_is_deterministic_and_evaluates_from_the_bench_names(toy_run, tmp_path):
    _, out, data = toy_run
    r0 = json.loads((out / "results.json").read_text())
    out2, data2 = tmp_path / "out", tmp_path / "data"
    assert main(["robustness", "--preset", "intercept-toy", "--train", "--speeds", "1", "2", "--out", str(out2),
                 "--data-root", str(data2), "--no-progress"]) == 0
    r = json.loads((out2 / "results.json").read_text())
    assert r["rows"] == r0["rows"] and r["checkpoints"] == r0["checkpoints"] and r["datasets"] == r0["datasets"]
    for part in ("train", "test"):
        a, b = data / r0["datasets"][part]["path"], data2 / r["datasets"][part]["path"]
        files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file() and p.name != ".generate.lock")
        assert files and all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    out3 = tmp_path / "eval"
    assert main(["robustness", "--preset", "intercept-toy", "--ckpt-dir", str(out / "checkpoints"), "--speeds", "1",
                 "2", "--out", str(out3), "--data-root", str(data), "--no-progress"]) == 0
    assert json.loads((out3 / "results.json").read_text())["rows"] == r0["rows"]


def test_intercept_preset_without_checkpoints_exits_2(tmp_path, capsys):
    assert main(["robustness", "--preset", "intercept-toy", "--ckpt-dir", str(tmp_path / "none"), "--out",
                 str(tmp_path / "o"), "--data-root", str(tmp_path / "d"), "--no-progress"]) == 2
    assert "rvt.pt: checkpoint not found" in capsys.readouterr().err
