"""Probes that set the study's recipe, measured on validation data only (never on the test set).

Three questions, the first two answered at equal compute (same steps, batch, sequence length, resolution and model),
the third per unit of compute:

1. **Object size** — does a narrower lens (larger boxes at the same sensor, model and cost) raise zero-delay sAP and
   sAP75? RVT trained from scratch on observation targets (the study's shared initialisation recipe) for
   ``--size-steps`` on the 1× training set of the study scene at each lens of ``--hfovs``; validation sAP at Δ = 0
   every ``--size-every`` steps; the box-size distribution of each training set (``simbench inspect``'s numbers).
2. **Fusion** — which fine-tune makes the Cross-Time Fusion Module use the past? ChronoFuse fine-tuned from the same
   RVT checkpoint (``--init``, default the shipped ``rvt_1x``) for ``--fusion-steps`` with the study's fine-tune
   recipe, for each candidate of `FUSION_CANDIDATES` (the paper's init with and without a fusion-only warm-up over
   the first half, the gated init) next to FT-only; validation sAP at Δ with and without the past
   (``val_sAP_nopast``: the cached pyramid replaced by the present one) every ``--fusion-every`` steps.
3. **Head stride** (``--only head``; not part of the default call) — does a finer head (levels at strides 4/8/16 px,
   `chronofuse.models.ModelConfig.fpn_in_stages` (1, 2, 3)) beat the default one (8/16/32 px) per unit of compute?
   RVT from scratch on observation targets, as the size probe, at lens ``--head-hfov`` (default 30°), for
   ``--head-steps`` with each head (`HEADS`), same batch, sequence length and steps; validation sAP, sAP50, sAP75 at
   Δ = 0 every ``--head-every`` steps, and each run's training step time (s/step: the median over its log rows of
   the optimizer steps' wall time, validation excluded; the two runs train at the same time in one-thread
   processes, so they see the same load). Writes ``recipe-head.md``, ``recipe-head.json``, ``recipe-head.png``
   (the size and fusion records stay as they are).

The committed probe records are of a 30° study scene (`RECORD_LENS`): a lens's data is seeded by that lens alone
(`scene_for`), the head probe defaults to 30° and the fusion probe to the 30° RVT_1x (`rvt_1x-lens30.pt`), so the
commands below rerun the records whatever lens ``scenes/study.yaml`` holds.

Every run is a `chronofuse.train` run built by `simbench.study.models.train_config` (the study's own recipe), two at
a time in one-thread processes, resumable (rerunning the command skips finished runs). Writes ``recipe.md``,
``recipe.json`` and ``recipe.png`` to ``--out``.

    .venv/bin/python benchmarks/study_recipe.py --out results/robustness/recipe --data-root data/recipe
    .venv/bin/python benchmarks/study_recipe.py --only head --out results/robustness/recipe --data-root data/recipe
    # a dry run of the head probe's wiring on any 1x dataset (e.g. chronofuse.data.synthetic's toy one):
    .venv/bin/python benchmarks/study_recipe.py --only head --head-data DIR --head-steps 2 --head-every 1 \
        --workers 1 --out OUT --data-root ROOT
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

from chronofuse.checkpoint import read_checkpoint
from chronofuse.fileio import atomic_write_bytes, atomic_write_json
from chronofuse.models import get_config
from chronofuse.train import read_log, train
from simbench.generate import generate_dataset
from simbench.generate.config import make_config
from simbench.generate.pipeline import GENERATION
from simbench.inspect import dataset_summary
from simbench.resources import checkpoints_dir
from simbench.scenes import scenes_dir
from simbench.study.models import MODELS, PRETRAIN_1X, train_config, worker_init
from simbench.study.presets import get_preset

#: fusion candidates: (name, variant, fusion_init, warm-up steps as a fraction of the fine-tune)
FUSION_CANDIDATES = (("FT-only", "ft-only", "paper", 0.0),
                     ("paper init", "chronofuse", "paper", 0.0),
                     ("paper init + warm-up", "chronofuse", "paper", 0.5),
                     ("gate init", "chronofuse", "gate", 0.0))
#: head candidates: (name, `ModelConfig.fpn_in_stages`)
HEADS = (("default head", (2, 3, 4)), ("stride-4 head", (1, 2, 3)))


#: the study scene's lens (deg) when the committed probes were recorded (`results/robustness/recipe`): its arm is
#: named like the study scene (`scene_for`), so it draws the scenes it drew then; the head probe's default lens
RECORD_LENS = 30.0


def scene_for(hfov: float, root: Path) -> str:
    """A copy of the study scene with horizontal field of view `hfov` (deg), written under `root`.

    The copy's ``name`` seeds its scenes (`simbench.assembly`: crc32 of the name), so it is fixed by the lens alone,
    whatever lens ``scenes/study.yaml`` holds today: the study's own name at `RECORD_LENS`, ``<study>-hfov<lens>``
    at any other, as when the committed probes were recorded.
    """
    base = get_preset("full").scene
    src = yaml.safe_load((scenes_dir() / f"{base}.yaml").read_text())
    src["name"] = base if float(hfov) == RECORD_LENS else f"{base}-hfov{hfov:g}"
    src["camera"]["hfov_deg"] = float(hfov)
    path = root / f"{base}-hfov{hfov:g}.yaml"
    root.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(src, sort_keys=False))
    return str(path)


def ensure_1x(root: Path, hfov: float, workers: int) -> Path:
    """The study's 1× training/validation set at lens `hfov` (generated once, then reused)."""
    p = get_preset("full")
    spec = p.train_data
    cfg = make_config(scene=scene_for(hfov, root), speeds=(1.0,), sequences=spec.sequences,
                      duration_s=spec.duration_s, splits=spec.splits, resolution=p.resolution, seed=spec.seed,
                      dvs=p.dvs, label_hz=p.label_hz)
    out = data_dir(root, hfov)
    generate_dataset(cfg, out, workers=workers, progress=True)
    return out


def data_dir(root: Path, hfov: float) -> Path:
    """Where `ensure_1x` writes the 1× set of lens `hfov` (named by the generator generation)."""
    return root / f"train1x-hfov{hfov:g}-g{GENERATION}"


def generation_of(data: Path) -> int:
    """The generator generation that wrote `data` (`dataset.json`; 1 where none is recorded)."""
    gen = json.loads((data / "dataset.json").read_text()).get("generator")
    return int(gen.get("generation", 1)) if isinstance(gen, dict) else 1


def box_sides(data: Path) -> dict[str, float | None]:
    """Longer box side P10/P50/P90 (px) and the share below 8 px of the 1× training split (`simbench inspect`)."""
    b = dataset_summary(data)["speed_1x/train"]["box_side_px"]
    p = b["p10_p50_p90"] or [None] * 3
    return {"p10": p[0], "p50": p[1], "p90": p[2], "below_8px": b["below_8px"]}


def _run(cfg_dict: dict, out: str) -> str:
    from chronofuse.runconfig import TrainConfig
    cfg = TrainConfig.from_dict(cfg_dict)
    last = Path(out) / "last.pt"
    if last.is_file():
        if int(read_checkpoint(last)["step"]) >= cfg.steps:
            return out
        train(cfg, out, resume=True, progress=False)
    else:
        train(cfg, out, resume=False, progress=False)
    return out


def jobs(args: argparse.Namespace, data: dict[float, Path]) -> list[tuple[str, dict, Path]]:
    """(group, TrainConfig dict, run folder) of every run of the probes `args.only` selects (None: size and
    fusion)."""
    out = []
    if args.only in (None, "size"):
        size_preset = get_preset("full", val_sap_every=args.size_every)
        for hfov, d in data.items():
            cfg = train_config(size_preset, PRETRAIN_1X, d, args.size_steps)
            out.append(("size", dataclasses.asdict(cfg), args.data_root / "runs" / f"rvt-hfov{hfov:g}"))
    if args.only in (None, "fusion"):
        spec = {s.variant: s for s in MODELS if not s.mix}
        for name, variant, init, warm in fusion_candidates(args):
            preset = get_preset("full", val_sap_every_finetune=args.fusion_every, fusion_init=init,
                                fusion_warmup_steps=int(round(warm * args.fusion_steps)))
            cfg = train_config(preset, spec[variant], data[args.hfovs[0]], args.fusion_steps, init=args.init)
            out.append(("fusion", dataclasses.asdict(cfg), args.data_root / "runs" / name.replace(" ", "_")
                        .replace("+", "plus")))
    if args.only == "head":
        out += head_jobs(args, data)
    return out


def fusion_candidates(args: argparse.Namespace) -> tuple[tuple[str, str, str, float], ...]:
    """The entries of `FUSION_CANDIDATES` named by ``--fusion-candidates`` (all by default), in that order."""
    names = args.fusion_candidates
    return FUSION_CANDIDATES if names is None else tuple(c for c in FUSION_CANDIDATES if c[0] in names)


def head_jobs(args: argparse.Namespace, data: dict[float, Path]) -> list[tuple[str, dict, Path]]:
    """The head probe's runs: the size probe's RVT-from-scratch config on the (single) lens of `data`, one run per
    head of `HEADS` (`TrainConfig.fpn_in_stages`), in ``runs/head-s<finest stride>-hfov<lens>`` (or
    ``runs/head-s…-data-<folder>`` for ``--head-data``)."""
    (hfov, d), = data.items()
    preset = get_preset("full", val_sap_every=args.head_every)
    tag = f"data-{d.name}" if args.head_data is not None else f"hfov{hfov:g}"
    out = []
    for _, stages in HEADS:
        cfg = dataclasses.replace(train_config(preset, PRETRAIN_1X, d, args.head_steps), fpn_in_stages=stages)
        finest = get_config(cfg.size, **cfg.model_overrides()).level_strides[0]
        out.append(("head", dataclasses.asdict(cfg), args.data_root / "runs" / f"head-s{finest}-{tag}"))
    return out


def curve(run: Path, column: str) -> list[tuple[int, float]]:
    return [(int(r["step"]), float(r[column])) for r in read_log(run / "log.csv") if r.get(column)]


def _size_section(args: argparse.Namespace, data: dict[float, Path], runs: list, rec: dict) -> list[str]:
    lines = [f"## Object size: lens against zero-delay sAP at equal compute (RVT from scratch, {args.size_steps} "
             "steps)", "", "| lens | box side P10/P50/P90 px | < 8 px | " +
             " | ".join(f"sAP@0 step {s}" for s in range(args.size_every, args.size_steps + 1, args.size_every))
             + " | sAP50 | sAP75 (last) |", "|---|---|---:|" + "---:|" * (args.size_steps // args.size_every + 2)]
    for (_, _, run), hfov in zip(runs, data):
        sides = box_sides(data[hfov])
        saps = curve(run, "val_sAP")
        last = read_log(run / "log.csv")[-1]
        rec["size"][f"{hfov:g}"] = {"box_sides": sides, "val_sAP": saps, "val_sAP50": last.get("val_sAP50"),
                                    "val_sAP75": last.get("val_sAP75")}
        lines.append(f"| {hfov:g}° | {sides['p10']:.0f}/{sides['p50']:.0f}/{sides['p90']:.0f} | "
                     f"{100 * sides['below_8px']:.0f} % | " + " | ".join(f"{v:.2f}" for _, v in saps)
                     + f" | {float(last['val_sAP50']):.2f} | {float(last['val_sAP75']):.2f} |")
    return lines + [""]


def step_seconds(run: Path, cfg: dict) -> float | None:
    """Median training step time (s/step) over the log rows of `run`: batch · seq_len / ``samples_per_s``, which the
    loop measures over the optimizer steps of each logged interval (validation excluded)."""
    rates = [float(r["samples_per_s"]) for r in read_log(run / "log.csv") if r.get("samples_per_s")]
    if not rates:
        return None
    return statistics.median(int(cfg["batch_size"]) * int(cfg["seq_len"]) / r for r in rates)


def _head_section(args: argparse.Namespace, data: dict[float, Path], runs: list, rec: dict) -> list[str]:
    from chronofuse.inference import load_checkpoint
    from chronofuse.models import count_parameters

    (hfov, d), = data.items()
    sides = box_sides(d)
    lens = None if args.head_data is not None else hfov   # --head-data: a set of unknown lens
    rec["head_data"] = {"lens_deg": lens, "data": d.name, "box_sides": sides}
    side_txt = "/".join("–" if sides[k] is None else f"{sides[k]:.0f}" for k in ("p10", "p50", "p90"))
    lines = [f"## Head stride: zero-delay sAP per unit of compute (RVT from scratch, {args.head_steps} steps)", "",
             f"Data `{d.name}` ({'--head-data' if lens is None else f'the study lens, {lens:g}°'}): box side "
             f"P10/P50/P90 {side_txt} px.", "",
             "| head | levels px | parameters | " + " | ".join(
                 f"sAP@0 step {s}" for s in range(args.head_every, args.head_steps + 1, args.head_every))
             + " | sAP50 (last) | sAP75 (last) | s/step | × default s/step | run wall s |",
             "|---|---|---:|" + "---:|" * (args.head_steps // args.head_every + 5)]
    base_s = None
    for (_, cfg, run), (name, _stages) in zip(runs, HEADS):
        model, _ = load_checkpoint(run / "last.pt")
        saps, last = curve(run, "val_sAP"), read_log(run / "log.csv")[-1]
        sec = step_seconds(run, cfg)
        base_s = sec if base_s is None else base_s
        rel = f"{sec / base_s:.2f}" if sec and base_s else "–"
        strides = "/".join(str(s) for s in model.level_strides)
        rec["head"][name] = {"fpn_in_stages": list(model.config.fpn_in_stages), "level_strides_px": strides,
                             "parameters": count_parameters(model), "val_sAP": saps,
                             "val_sAP50": last.get("val_sAP50"), "val_sAP75": last.get("val_sAP75"),
                             "step_s": sec, "elapsed_s": last.get("elapsed_s")}
        lines.append(f"| {name} | {strides} | {count_parameters(model):,} | "
                     + " | ".join(f"{v:.2f}" for _, v in saps)
                     + f" | {float(last['val_sAP50']):.2f} | {float(last['val_sAP75']):.2f} | "
                     + ("–" if sec is None else f"{sec:.2f}") + f" | {rel} | {last.get('elapsed_s') or '–'} |")
    return lines + ["", "s/step: median over the log rows of the optimizer steps' wall time (validation excluded); "
                    "the runs share the machine's load, so compare them with each other only.", ""]


def _fusion_section(args: argparse.Namespace, runs: list, rec: dict) -> list[str]:
    lines = [f"## Fusion: does the module use the past? ({args.fusion_steps}-step fine-tunes from "
             f"`{Path(args.init).name}`, sAP at Δ)", "",
             "| candidate | val sAP by step | @no-past by step | best (step) | past − no past, last | run wall s |",
             "|---|---|---|---:|---:|---:|"]
    for (_, cfg, run), (name, *_rest) in zip(runs, fusion_candidates(args)):
        saps, nop = curve(run, "val_sAP"), curve(run, "val_sAP_nopast")
        best = max(saps, key=lambda t: t[1])
        rec["fusion"][name] = {"val_sAP": saps, "val_sAP_nopast": nop, "config": {
            k: cfg[k] for k in ("variant", "fusion_init", "fusion_warmup_steps", "fusion_lr_mult", "lr", "steps")}}
        by_step = " / ".join(f"{v:.2f}" for _, v in saps)
        nop_txt = " / ".join(f"{v:.2f}" for _, v in nop) if nop else "–"
        gap = f"{saps[-1][1] - nop[-1][1]:+.2f}" if nop else "–"
        wall = read_log(run / "log.csv")[-1].get("elapsed_s") or "–"
        lines.append(f"| {name} | {by_step} | {nop_txt} | {best[1]:.2f} ({best[0]}) | {gap} | {wall} |")
    return lines + [""]


def report(args: argparse.Namespace, data: dict[float, Path], runs: list[tuple[str, dict, Path]],
           elapsed_s: float) -> dict:
    """``recipe.md`` / ``recipe.json`` / ``recipe.png`` of the probes in `runs`."""
    rec: dict = {"command": " ".join(["benchmarks/study_recipe.py", *sys.argv[1:]]), "elapsed_s": round(elapsed_s),
                 "load_average": os.getloadavg(), "size": {}, "fusion": {},
                 "generation": {f"{h:g}": generation_of(d) for h, d in data.items()}}
    lines = ["# Study recipe probes (validation data only)", "",
             f"Command: `.venv/bin/python {rec['command']}` (this call {elapsed_s / 60:.0f} min wall, load average at "
             f"its end {rec['load_average'][0]:.1f}; finished runs are reused, each run's own wall time is in its "
             "row and `logs/`). Scene `study` at 192×128, 1× training set of the "
             "full preset (27 train / 5 validation scenes × 3 s); model `nano`; batch 8 × 4 steps; two one-thread "
             "processes. sAP: COCO AP@.50:.95 of causal predictions (score ≥ 0.01, NMS 0.45) on the 5 validation "
             "scenes (no interval: a probe to choose settings, not a finding). Data written by generator "
             f"generation {', '.join(str(generation_of(d)) for d in data.values())}.", ""]
    size = [r for r in runs if r[0] == "size"]
    fusion = [r for r in runs if r[0] == "fusion"]
    head = [r for r in runs if r[0] == "head"]
    if size:
        lines += _size_section(args, data, size, rec)
    if fusion:
        lines += _fusion_section(args, fusion, rec)
    stem = "recipe"
    if head:
        stem = "recipe-head"
        rec["head"] = {}
        lines += _head_section(args, data, head, rec)
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(args.out / f"{stem}.md", text.encode())
    atomic_write_json(args.out / f"{stem}.json", rec)
    (plot_head if head else plot)(rec, args.out / f"{stem}.png")
    print(text)
    return rec


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finish(fig, axes, titles, path: Path) -> None:
    """Label the step axes, then write the figure as a PNG (atomically) and close it."""
    import io

    for ax, title in zip(axes, titles):
        ax.set_xlabel("step")
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    _pyplot().close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot(rec: dict, path: Path) -> None:
    fig, axes = _pyplot().subplots(1, 2, figsize=(11, 4))
    axes[0].set_visible(bool(rec["size"]))
    axes[1].set_visible(bool(rec["fusion"]))
    for hfov, r in rec["size"].items():
        if r["val_sAP"]:
            axes[0].plot(*zip(*r["val_sAP"]), marker="o", label=f"{hfov}° lens")
    for name, r in rec["fusion"].items():
        if r["val_sAP"]:
            line, = axes[1].plot(*zip(*r["val_sAP"]), marker="o", label=name)
            if r["val_sAP_nopast"]:
                axes[1].plot(*zip(*r["val_sAP_nopast"]), ls=":", marker="x", color=line.get_color())
    _finish(fig, axes, ("RVT from scratch: validation sAP at Δ = 0", "fine-tunes: validation sAP at Δ "
                        "(dotted: @no-past)"), path)


def plot_head(rec: dict, path: Path) -> None:
    """Validation sAP at Δ = 0 by step of each head (`recipe-head.png`)."""
    fig, ax = _pyplot().subplots(figsize=(5.5, 4))
    for name, r in rec["head"].items():
        if r["val_sAP"]:
            ax.plot(*zip(*r["val_sAP"]), marker="o", label=f"{name} ({r['level_strides_px']} px, "
                    f"{r['step_s'] or float('nan'):.2f} s/step)")
    _finish(fig, [ax], ["RVT from scratch: validation sAP at Δ = 0 by head"], path)


def _data(args: argparse.Namespace) -> dict[float, Path]:
    """{lens: 1× set} of the selected probes: the size probe's lenses, the fusion probe's first one, the head
    probe's ``--head-hfov`` (or ``--head-data``)."""
    if args.only == "head":
        lens = args.head_hfov
        if args.head_data is not None:
            return {lens: args.head_data}
        hfovs = [lens]
    else:
        hfovs = args.hfovs if args.only != "fusion" else args.hfovs[:1]
    return ({h: data_dir(args.data_root, h) for h in hfovs} if args.report_only
            else {h: ensure_1x(args.data_root, h, args.workers) for h in hfovs})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("results/robustness/recipe"))
    ap.add_argument("--data-root", type=Path, default=Path("data/recipe"))
    ap.add_argument("--hfovs", type=float, nargs="+", default=[30.0, 20.0], help="lenses (deg); the first is the "
                    "fusion probe's data")
    ap.add_argument("--size-steps", type=int, default=800)
    ap.add_argument("--size-every", type=int, default=200)
    ap.add_argument("--fusion-steps", type=int, default=300)
    ap.add_argument("--fusion-every", type=int, default=100)
    ap.add_argument("--fusion-candidates", nargs="+", default=None, metavar="NAME",
                    choices=[c[0] for c in FUSION_CANDIDATES],
                    help="fusion probe: only these candidates (default all: "
                         + ", ".join(repr(c[0]) for c in FUSION_CANDIDATES) + ")")
    ap.add_argument("--head-steps", type=int, default=800, help="steps of each head probe run (default 800)")
    ap.add_argument("--head-every", type=int, default=200, help="head probe: validation sAP every N steps")
    ap.add_argument("--head-hfov", type=float, default=RECORD_LENS,
                    help=f"head probe: lens (deg) of its 1x set (default {RECORD_LENS:g}, the committed record's)")
    ap.add_argument("--head-data", type=Path, default=None, metavar="DIR",
                    help="head probe: train on this 1x dataset (speed_1x/train, speed_1x/val) instead of generating "
                         "the study's at its lens, e.g. a toy set for a dry run")
    ap.add_argument("--init", default=str(checkpoints_dir() / "rvt_1x-lens30.pt"),
                    help="RVT checkpoint of the fusion probe's fine-tunes (default: the 30-degree RVT_1x the committed "
                         "record started from)")
    ap.add_argument("--workers", type=int, default=2, help="generation and training processes")
    ap.add_argument("--only", choices=["size", "fusion", "head"], default=None,
                    help="run and report one probe (default: size and fusion; head runs only when named, and writes "
                         "recipe-head.*)")
    ap.add_argument("--report-only", action="store_true", help="report the finished runs; generate and train nothing")
    args = ap.parse_args()
    if min(args.size_steps, args.size_every, args.fusion_steps, args.fusion_every, args.head_steps,
           args.head_every, args.workers) < 1:
        ap.error("steps, --*-every and --workers must be >= 1")
    t0 = time.perf_counter()
    data = _data(args)
    runs = jobs(args, data)
    if not args.report_only:
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(args.workers, mp_context=ctx, initializer=worker_init, initargs=(1,)) as pool:
            for done in pool.map(_run, [c for _, c, _ in runs], [str(r) for *_, r in runs]):
                print(f"done: {done}", flush=True)
    report(args, data, runs, time.perf_counter() - t0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
