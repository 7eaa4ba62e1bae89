"""`generate_dataset`: validate, plan, resume, check disk space, run the jobs, write ``dataset.json``.

A folder is resumed only by the generator generation that began it (``dataset.json["generator"]["generation"]``,
absent = 1): another generation is refused before anything is touched.

Reliability rules: every sequence folder appears by an atomic rename once complete; a rerun of the same
command skips complete folders and deletes stale ``.tmp-*`` partials before redoing them; an output folder holding
a dataset with a different config, or anything that is not one of our datasets, is refused before a byte is
written; one generator at a time per output folder (an ``flock`` on ``OUT/.generate.lock``).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any, Iterator

from chronofuse.classes import synthetic_class_map
from chronofuse.errors import InputError
from chronofuse.fileio import atomic_write_json
from simbench.generate.backends import run_pool, run_ray, run_serial
from simbench.generate.config import SPLIT_NAMES, GenerateConfig
from simbench.generate.devices import gpu_device_ids
from simbench.generate.diskspace import check_free_space, estimate_bytes
from simbench.generate.pipeline import GENERATION, TMP_PREFIX, generator_record, is_complete
from simbench.generate.plan import SequenceJob, plan_jobs

DATASET_JSON = "dataset.json"
LOCK_NAME = ".generate.lock"


def check_scene(name: str) -> None:
    """Raise `InputError` for an unknown scene (asks `simbench.scenes.load_scene`)."""
    from simbench.scenes import load_scene
    load_scene(name)


def git_commit() -> str | None:
    """Commit of the source tree this package runs from (with ``-dirty`` if modified), or None."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"], cwd=here,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def read_dataset_json(out: Path) -> dict[str, Any] | None:
    p = Path(out) / DATASET_JSON
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: corrupt dataset.json ({exc}); refusing to write into {out}") from None


def check_output_folder(out: Path, config: GenerateConfig) -> None:
    """Refuse `out` if it is a file, holds a dataset with another config, or holds something else."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: output exists and is not a folder")
    existing = read_dataset_json(out)
    if existing is not None:
        if "timewarp" in existing or existing.get("format") != "simbench":
            raise InputError(f"{out} holds a dataset that `simbench generate` did not write (timewarped or "
                             f"foreign); refusing to write into it")
        gen = existing.get("generator")
        old_gen = int(gen.get("generation", 1)) if isinstance(gen, dict) else 1  # generation 1 did not record it
        if old_gen != GENERATION:
            raise InputError(f"{out} holds a dataset of generator generation {old_gen}, this is generation "
                             f"{GENERATION} (different frames and events): regenerate it into a new --out, or "
                             f"resume it with a generation-{old_gen} simbench")
        old = existing.get("config")
        if old != config.to_dict():
            diff = sorted(k for k in set(old or {}) | set(config.to_dict())
                          if (old or {}).get(k) != config.to_dict().get(k))
            raise InputError(f"{out} holds a dataset with a different config (differs in: {', '.join(diff)}); "
                             f"use another --out or the same arguments to resume")
        return
    if out.is_dir():
        other = [p.name for p in out.iterdir() if p.name != LOCK_NAME and not p.name.startswith(TMP_PREFIX)]
        if other:
            raise InputError(f"{out} is not empty and holds no {DATASET_JSON} (found {other[0]!r}); refusing to "
                             f"write into it")


class _Lock:
    def __init__(self, out: Path) -> None:
        self._fd = os.open(Path(out) / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            raise InputError(f"another `simbench generate` is writing to {out}") from None

    def release(self) -> None:
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)


def check_request(config: Any, out: str | Path, workers: int) -> Path:
    """The checks before a dataset writer (`generate_dataset`, `simbench.envs.rollouts.record_rollouts`) touches
    anything: `config` valid (its ``validate()``), `workers` >= 1, its scene known and `out` free for it
    (`check_output_folder`). Returns `out` as a Path."""
    config.validate()
    if int(workers) < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    check_scene(config.scene)
    out = Path(out)
    check_output_folder(out, config)
    return out


@contextlib.contextmanager
def locked_output(out: Path, config: Any) -> Iterator[None]:
    """While active, `out` exists and is locked (one writer at a time), checked again for `config` under the
    lock, with its stale partials removed; the lock is released on exit."""
    out.mkdir(parents=True, exist_ok=True)
    lock = _Lock(out)
    try:
        check_output_folder(out, config)
        remove_partials(out)
        yield
    finally:
        lock.release()


def remove_partials(out: Path) -> int:
    """Delete stale ``.tmp-*`` folders/files left by an interrupted run; returns how many."""
    n = 0
    for p in Path(out).glob(f"{TMP_PREFIX}*"):  # e.g. a dataset.json write cut short
        if p.is_file():
            p.unlink(missing_ok=True)
            n += 1
    for speed_dir in Path(out).glob("speed_*x"):
        for p in list(speed_dir.glob(f"*/{TMP_PREFIX}*")) + list(speed_dir.glob(f"*/*/{TMP_PREFIX}*")):
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)
            n += 1
    return n


def dataset_stats(out: Path, jobs: list[SequenceJob]) -> dict[str, Any]:
    """Per speed and split: sequences, duration (s), events, events/s, boxes, boxes per class, bytes and
    generation_s (sum of the per-sequence wall times in meta.json; parallel runs overlap them)."""
    stats: dict[str, Any] = {}
    total_bytes = 0
    for job in jobs:
        folder = Path(out) / job.rel_dir
        if not is_complete(folder):
            continue
        meta = json.loads((folder / "meta.json").read_text())
        c = meta.get("counts", {})
        s = stats.setdefault(job.speed_name, {}).setdefault(job.split, {
            "sequences": 0, "duration_s": 0.0, "events": 0, "boxes": 0, "boxes_per_class": {}, "bytes": 0,
            "generation_s": 0.0})
        nbytes = sum(f.stat().st_size for f in folder.iterdir() if f.is_file())
        s["sequences"] += 1
        s["duration_s"] += int(meta["duration_us"]) / 1e6
        s["events"] += int(c.get("events", 0))
        s["boxes"] += int(c.get("boxes", 0))
        for k, v in c.get("boxes_per_class", {}).items():
            s["boxes_per_class"][k] = s["boxes_per_class"].get(k, 0) + int(v)
        s["bytes"] += nbytes
        s["generation_s"] += float(meta.get("timings", {}).get("total", 0.0))
        total_bytes += nbytes
    for sp in stats.values():
        for s in sp.values():
            s["events_per_s"] = s["events"] / s["duration_s"] if s["duration_s"] else 0.0
    return {"per_speed": stats, "total_bytes": total_bytes}


def dataset_record(config: GenerateConfig, jobs: list[SequenceJob], complete: bool,
                   stats: dict[str, Any] | None) -> dict[str, Any]:
    """The content of ``dataset.json``."""
    seqs: dict[str, dict[str, Any]] = {}
    for j in jobs:
        seqs.setdefault(j.name, {"index": j.index, "split": j.split, "seeds": {"scene": j.scene_seed,
                                                                               "dvs": j.dvs_seed}})
    splits = {s: sorted(n for n, v in seqs.items() if v["split"] == s) for s in SPLIT_NAMES}
    return {
        "format": "simbench",
        "generator": {**generator_record(), "git_commit": git_commit()},
        "config": config.to_dict(),
        "config_sha256": config.digest(),
        "speeds": {name: k for name, k in zip(config.speed_names, config.speeds)},
        "seeds": {"dataset": config.seed, "sequences": {n: v["seeds"] for n, v in seqs.items()},
                  "derivation": "numpy SeedSequence(entropy=seed, spawn_key=(index, stream)); "
                                "stream 0 scene, 1 DVS, split permutation spawn_key=(2,)"},
        "splits": splits,
        "class_map": synthetic_class_map(),
        "complete": complete,
        "stats": stats,
    }


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, unit="seq", desc="generate", disable=not enabled, dynamic_ncols=True,
                mininterval=1.0)


def generate_dataset(config: GenerateConfig, out: str | Path, workers: int = 1, ray_address: str | None = None,
                     use_ray: bool = False, progress: bool = True, source_factory: str | None = None,
                     check_space: bool = True) -> dict[str, Any]:
    """Generate (or resume) the dataset of `config` under `out`. Returns the ``dataset.json`` record.

    Args:
        workers: parallel jobs: ``> 1`` → spawn process pool; with Ray and no address → the local instance's
            ``num_cpus`` (ignored for an existing cluster, which uses all its CPUs).
        use_ray, ray_address: run jobs as Ray tasks on the cluster at `ray_address` (None/"" → local instance).
        progress: show a tqdm bar (sequences done, simulated s per wall s, ETA).
        source_factory: test hook ``"module:function"`` replacing the MuJoCo source (see `pipeline`).
    """
    out = check_request(config, out, workers)
    jobs = plan_jobs(config)
    todo = [j for j in jobs if not is_complete(out / j.rel_dir)]
    if check_space and todo:
        check_free_space(out, estimate_bytes(todo))
    with locked_output(out, config):
        if read_dataset_json(out) is None or todo:
            atomic_write_json(out / DATASET_JSON, dataset_record(config, jobs, complete=False, stats=None))
        done_before = len(jobs) - len(todo)
        # longest jobs first (higher speed → more renders) for better load balance; output does not depend on it
        order = sorted(todo, key=lambda j: (-j.speed, j.index))
        gpu_ids = gpu_device_ids() if order else []
        if use_ray:
            results: Iterator[dict[str, Any]] = run_ray(order, str(out), source_factory, ray_address, workers,
                                                        gpu_ids=gpu_ids)
        elif workers > 1:
            results = run_pool(order, str(out), source_factory, workers, gpu_ids=gpu_ids)
        else:
            results = run_serial(order, str(out), source_factory, gpu_ids=gpu_ids)
        t0 = time.perf_counter()
        sim_us = 0
        with _progress(len(jobs), done_before, progress) as bar:
            for res in results:
                sim_us += int(res["duration_us"])
                wall = max(time.perf_counter() - t0, 1e-9)
                bar.set_postfix_str(f"{sim_us / 1e6 / wall:.3f} sim s/wall s", refresh=False)
                bar.update(1)
        missing = [j.rel_dir for j in jobs if not is_complete(out / j.rel_dir)]
        if missing:
            raise RuntimeError(f"{len(missing)} sequences incomplete after the run (first: {missing[0]})")
        record = dataset_record(config, jobs, complete=True, stats=dataset_stats(out, jobs))
        record["stats"]["wall_s_last_run"] = round(time.perf_counter() - t0, 3)
        old = read_dataset_json(out)
        if old is not None and old.get("complete") and not todo:
            return old
        atomic_write_json(out / DATASET_JSON, record)
        return record


__all__ = ["generate_dataset", "check_output_folder", "dataset_stats", "remove_partials"]
