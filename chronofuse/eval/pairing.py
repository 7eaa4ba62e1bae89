"""Pairing predictions with ground truth in time: the fixed-horizon and the measured-latency (streaming) protocols.

Vocabulary (all times int64 µs):

* a *step* is one prediction time t_k: the observation cutoff of the events the boxes were computed from (the
  ``t`` field of a prediction row). The step grid of a sequence is `step_times[seq]` when given (exact: give it
  whenever you can, `chronofuse eval --ckpt` does). Otherwise it is inferred from the prediction rows: their
  unique ``t``, completed to a regular grid when there are at least 3 and all gaps are multiples of the smallest
  one, and that grid extended over the labels' span, back to the first ground-truth time − Δ (not before t = 0)
  and on to the last ground-truth time (a step whose output was empty has no row; without the completion and the
  extension, leading/trailing/inner steps with no detections would drop their ground truth from the evaluation
  and reward an empty output). ``info["step_grid"]`` counts the rule used per sequence;
* an *image* is one (sequence, ground-truth time τ) pair. The ground-truth times of a sequence are
  `label_times[seq]` united with the unique ``t`` of its labels when given (pass the full label grid so that every
  annotated frame counts, with or without objects: false positives there are penalised). Without it they are the
  label rows' times completed to the regular grid they lie on (within 1 µs of k·period, as rounded label clocks
  give; ``info["gt_grid"]`` counts the rule), so frames with no boxes between annotated ones still count;
* `tolerance_us` (per sequence, default half the median spacing of its ground-truth times, 0 for a single time)
  absorbs grids that do not line up exactly.

Fixed horizon Δ (the training-target rule of `chronofuse.data`, seen from the step): step t_k targets the
ground-truth time τ nearest to t_k + Δ with ``|τ − (t_k + Δ)| ≤ tolerance`` (ties: the earlier τ). When several
steps target the same τ, the one nearest to it wins (ties: the earlier step); each targeted time is an image with
its step's rows as detections (a targeted step with no rows is an image with no detections: all its ground truth is
missed). ``images="all"`` (the default here and in `chronofuse.eval.EvalConfig`: every annotated frame is scored,
as the official mtli/sAP code does, so missing output can never raise a score) also keeps the ground-truth times no
step targets (before t_0 + Δ, after the last step, or between steps when steps are sparser than labels) as images
without detections (counted in ``n_images_without_prediction``); ``images="targeted"`` evaluates only the targeted
times. Steps that target nothing are not scored (their rows are counted in ``n_pred_unpaired``). Δ = 0 gives the
zero-delay reference.

Streaming (Li et al., "Towards Streaming Perception", mtli/sAP ``det/streaming_eval.py``): a single worker; the
output of step k is available at ``start_k + runtime_k`` (see `chronofuse.eval.streaming.simulate_worker`); image τ
is paired with the latest output available at or before τ; before the first output exists, τ has no detections.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from chronofuse.errors import InputError
from chronofuse.io import BBOX_DTYPE
from chronofuse.perseq import SINGLE, as_sequences, as_times
from chronofuse.timegrid import half_spacing, nearest_index


@dataclass
class Pairs:
    """Result of pairing: images, and the ground-truth / detection rows of each image.

    Attributes:
        sequences: sequence names; images: structured arrays below are aligned per image.
        img_seq: sequence index of each image; img_time: its ground-truth time τ (µs); img_step: the paired step
            t_k (µs, −1 if none); img_id: COCO image id (1-based, consecutive).
        gt: BBOX_DTYPE ground-truth rows, gt_img: image index (0-based) of each.
        dt: BBOX_DTYPE prediction rows (``t`` = their step t_k), dt_img: image index of each.
        tolerance_us: tolerance used per sequence.
        info: protocol-specific counters (in_time, staleness, ...).
    """

    sequences: list[str]
    img_seq: np.ndarray
    img_time: np.ndarray
    img_step: np.ndarray
    gt: np.ndarray
    gt_img: np.ndarray
    dt: np.ndarray
    dt_img: np.ndarray
    tolerance_us: dict[str, int] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def img_id(self) -> np.ndarray:
        return np.arange(1, self.img_time.size + 1, dtype=np.int64)


def _gather(sorted_t: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of `sorted_t` equal to each key: (row indices, index of the key of each row), keys in order."""
    lo = np.searchsorted(sorted_t, keys, side="left")
    hi = np.searchsorted(sorted_t, keys, side="right")
    cnt = hi - lo
    total = int(cnt.sum())
    owner = np.repeat(np.arange(keys.size), cnt)
    first = np.cumsum(cnt) - cnt
    rows = np.repeat(lo, cnt) + (np.arange(total) - np.repeat(first, cnt))
    return rows.astype(np.int64), owner.astype(np.int64)


def complete_grid(times: np.ndarray, slack_us: int = 1) -> tuple[np.ndarray, bool]:
    """`times` (sorted unique int64 µs) completed to the regular grid t_0 + round(j·P) they lie on, if they do.

    P = span / round(span / median gap); every time must lie within `slack_us` of its grid point (rounded clocks:
    30 Hz labels are 0, 33333, 66667, ...). Grid points within `slack_us` of a given time are not added twice.
    Returns (times ∪ missing grid points, whether a grid was found); fewer than 3 times → (times, False).
    """
    t = np.asarray(times, dtype=np.int64)
    if t.size < 3:
        return t, False
    span = int(t[-1] - t[0])
    gap = float(np.median(np.diff(t)))
    n = int(round(span / gap)) if gap > 0 else 0
    if n < 2 or n > 100 * t.size:  # too sparse to call it a grid
        return t, False
    period = span / n
    j = np.round((t - t[0]) / period)
    if np.any(np.abs(t - (t[0] + j * period)) > slack_us):
        return t, False
    grid = t[0] + np.round(np.arange(n + 1) * period).astype(np.int64)
    have = np.zeros(n + 1, dtype=bool)
    have[j.astype(np.int64)] = True
    return np.union1d(t, grid[~have]), True


def ground_truth_times(labels: np.ndarray, extra: np.ndarray | None, rules: dict[str, int] | None = None) -> np.ndarray:
    """Sorted unique ground-truth times of one sequence: label rows ∪ `extra` (the given label grid), or, without
    `extra`, the label rows' times completed to their regular grid (`complete_grid`). `rules` counts the rule."""
    t = np.unique(labels["t"]).astype(np.int64)
    if extra is not None:
        rule = "given"
        t = np.union1d(t, extra) if extra.size else t
    else:
        t, found = complete_grid(t)
        rule = "regular grid completed from label rows" if found else "label rows"
    if rules is not None:
        rules[rule] = rules.get(rule, 0) + 1
    return t.astype(np.int64)


def _assemble(names: list[str], preds: dict[str, np.ndarray], labels: dict[str, np.ndarray],
              per_seq: list[tuple[np.ndarray, np.ndarray]], tol: dict[str, int], info: dict[str, Any]) -> Pairs:
    """Concatenate per-sequence (gt times, paired step or −1) into a `Pairs`."""
    img_seq, img_time, img_step, gts, gt_img, dts, dt_img = [], [], [], [], [], [], []
    n_img = 0
    n_unpaired_pred = 0
    for s, name in enumerate(names):
        taus, step = per_seq[s]
        lab = labels.get(name)
        pr = preds.get(name)
        img_seq.append(np.full(taus.size, s, dtype=np.int64))
        img_time.append(taus)
        img_step.append(step)
        if lab is not None and lab.size:
            rows, owner = _gather(lab["t"], taus)
            gts.append(lab[rows])
            gt_img.append(owner + n_img)
        if pr is not None and pr.size:
            has = np.flatnonzero(step >= 0)
            rows, owner = _gather(pr["t"], step[has])
            dts.append(pr[rows])
            dt_img.append(has[owner] + n_img)
            used = np.isin(pr["t"], step[has])
            n_unpaired_pred += int((~used).sum())
        n_img += taus.size

    def cat(xs: list[np.ndarray], dt: Any) -> np.ndarray:
        return np.concatenate(xs, dtype=dt) if xs else np.zeros(0, dtype=dt)
    info = dict(info)
    info["n_pred_unpaired"] = n_unpaired_pred
    return Pairs(sequences=names, img_seq=cat(img_seq, np.int64), img_time=cat(img_time, np.int64),
                 img_step=cat(img_step, np.int64), gt=cat(gts, BBOX_DTYPE), gt_img=cat(gt_img, np.int64),
                 dt=cat(dts, BBOX_DTYPE), dt_img=cat(dt_img, np.int64), tolerance_us=tol, info=info)


def _names(preds: dict[str, np.ndarray], labels: dict[str, np.ndarray]) -> list[str]:
    unknown = sorted(set(preds) - set(labels))
    if unknown:
        raise InputError(f"predictions for sequence {unknown[0]!r} which has no labels "
                         f"(known: {', '.join(sorted(labels)[:5])}{', ...' if len(labels) > 5 else ''})")
    return sorted(labels)


def infer_step_grid(pred_t: np.ndarray, gt_span: tuple[int, int] | None = None,
                    horizon_us: int = 0) -> tuple[np.ndarray, str]:
    """Step grid from prediction times (module docstring): (grid, rule).

    `gt_span` = (first, last) ground-truth time (µs): a regular grid is extended by whole periods back to
    ``max(0, first − horizon_us)`` and on to ``last``, so steps with no rows around the predicted ones count.
    """
    u = np.unique(np.asarray(pred_t, dtype=np.int64))
    if u.size >= 3:
        d = np.diff(u)
        m = int(d.min())
        if m > 0 and np.all(d % m == 0):
            lo, hi = int(u[0]), int(u[-1])
            if gt_span is not None:
                lo -= m * max(0, (lo - max(0, int(gt_span[0]) - int(horizon_us))) // m)
                hi += m * max(0, (int(gt_span[1]) - hi) // m)
                rule = "regular grid completed from rows, extended over the labels' span"
            else:
                rule = "regular grid completed from rows"
            return lo + m * np.arange((hi - lo) // m + 1, dtype=np.int64), rule
    return u, "unique prediction times"


def step_grid(name: str, preds: dict[str, np.ndarray], given: dict[str, np.ndarray],
              rules: dict[str, int], gt_times: np.ndarray | None = None, horizon_us: int = 0) -> np.ndarray:
    """The step grid of sequence `name` (given, or inferred over the span of `gt_times`), counting the rule used in
    `rules`."""
    if name in given:
        pr = preds.get(name)
        if pr is not None and pr.size and not np.all(np.isin(np.unique(pr["t"]), given[name])):
            raise InputError(f"step_times[{name!r}]: predictions at times that are not steps")
        rules["given"] = rules.get("given", 0) + 1
        return given[name]
    pr = preds.get(name)
    span = (int(gt_times[0]), int(gt_times[-1])) if gt_times is not None and gt_times.size else None
    grid, rule = infer_step_grid(pr["t"] if pr is not None else np.zeros(0, np.int64), span, horizon_us)
    rules[rule] = rules.get(rule, 0) + 1
    return grid


def pair_fixed_horizon(predictions: Any, labels: Any, horizon_us: int, *, tolerance_us: int | None = None,
                       label_times: Any = None, step_times: Any = None, images: str = "all") -> Pairs:
    """Fixed-horizon pairing: step t_k ↔ ground truth nearest t_k + Δ (module docstring). Δ = 0: zero delay."""
    horizon_us = int(horizon_us)
    if horizon_us < 0:
        raise InputError(f"horizon must be >= 0 µs, got {horizon_us}")
    if images not in ("targeted", "all"):
        raise InputError(f"images must be 'targeted' or 'all', got {images!r}")
    preds = as_sequences(predictions, "predictions")
    labs = as_sequences(labels, "labels")
    names = _names(preds, labs)
    ltimes = as_times(label_times, names, "label_times")
    stimes = as_times(step_times, names, "step_times")
    if tolerance_us is not None and int(tolerance_us) < 0:
        raise InputError(f"tolerance must be >= 0 µs, got {tolerance_us}")
    per_seq, tol, rules, gt_rules = [], {}, {}, {}
    n_untargeted = 0
    for name in names:
        taus = ground_truth_times(labs[name], ltimes.get(name), gt_rules)
        tol[name] = half_spacing(taus) if tolerance_us is None else int(tolerance_us)
        steps = step_grid(name, preds, stimes, rules, taus, horizon_us)
        target = steps + horizon_us
        j = nearest_index(taus, target, tol[name])          # GT index targeted by each step (ties: earlier τ)
        ok = np.flatnonzero(j >= 0)
        dist = np.abs(taus[j[ok]] - target[ok]) if ok.size else np.zeros(0, np.int64)
        # per targeted τ: the nearest step, ties → the earlier step
        order = np.lexsort((steps[ok], dist, j[ok]))
        jj, kk = j[ok][order], ok[order]
        first = np.r_[True, jj[1:] != jj[:-1]] if jj.size else np.zeros(0, bool)
        step_of = np.full(taus.size, -1, dtype=np.int64)
        step_of[jj[first]] = steps[kk[first]]
        if images == "targeted":
            keep = step_of >= 0
            n_untargeted += int((~keep).sum())
            taus, step_of = taus[keep], step_of[keep]
        per_seq.append((taus, step_of))
    info = {"protocol": "fixed", "horizon_us": horizon_us, "images": images,
            "n_gt_times_untargeted": n_untargeted, "step_grid": rules, "gt_grid": gt_rules}
    return _assemble(names, preds, labs, per_seq, tol, info)


def pair_streaming(predictions: Any, labels: Any, *, runtimes: Any, label_times: Any = None,
                   step_times: Any = None, seed: int = 0) -> Pairs:
    """Streaming pairing (module docstring): image τ gets the latest output available at or before τ.

    `runtimes`: a `RuntimeModel` (drawn in simulated time, seeded per sequence), or {sequence: per-step runtimes
    in µs aligned with that sequence's step grid} (measured), or a single array for a single sequence.
    ``info`` gets ``in_time`` (fraction of paired images whose output came from the latest step t_k ≤ τ),
    ``mean_staleness_us`` (mean τ − t_k over paired images), ``n_missed_images`` (no output yet), and worker counts.
    """
    from chronofuse.eval.streaming import RuntimeModel, sequence_rng, simulate_worker

    preds = as_sequences(predictions, "predictions")
    labs = as_sequences(labels, "labels")
    names = _names(preds, labs)
    ltimes = as_times(label_times, names, "label_times")
    stimes = as_times(step_times, names, "step_times")
    if isinstance(runtimes, np.ndarray):
        runtimes = {SINGLE: runtimes}
    if not isinstance(runtimes, (RuntimeModel, Mapping)):
        raise InputError("runtimes: expected a RuntimeModel or a dict {sequence: per-step runtimes in µs}")
    per_seq, tol, rules, gt_rules = [], {}, {}, {}
    n_paired = n_in_time = n_missed = n_processed = n_steps = 0
    stale_sum = 0
    for name in names:
        taus = ground_truth_times(labs[name], ltimes.get(name), gt_rules)
        tol[name] = 0
        pr = preds.get(name)
        if (not isinstance(runtimes, RuntimeModel) and name not in stimes and name in runtimes and pr is not None
                and np.asarray(runtimes[name]).size == np.unique(pr["t"]).size):
            stimes[name] = np.unique(pr["t"])   # measured runtimes given for the rows' own steps
        steps = step_grid(name, preds, stimes, rules, taus)
        if isinstance(runtimes, RuntimeModel):
            rt = runtimes.draw(sequence_rng(seed, name), steps.size)
        else:
            if name not in runtimes:
                if steps.size:
                    raise InputError(f"runtimes: no runtimes for sequence {name!r}")
                rt = np.zeros(0, np.int64)
            else:
                rt = np.asarray(runtimes[name])
                if rt.shape != steps.shape:
                    how = "given step_times" if name in stimes else "steps inferred from the prediction rows"
                    raise InputError(f"runtimes[{name!r}]: {rt.size} runtimes for {steps.size} {how}; pass "
                                     f"step_times={{sequence: every step time t_k (µs)}} aligned with the runtimes")
            rt = rt.astype(np.int64)
        proc, avail = simulate_worker(steps, rt, ordered_draws=isinstance(runtimes, RuntimeModel))
        n_processed += proc.size
        n_steps += steps.size
        m = np.searchsorted(avail, taus, side="right") - 1
        ok = m >= 0
        step = np.full(taus.size, -1, dtype=np.int64)
        step[ok] = steps[proc[m[ok]]]
        latest = np.searchsorted(steps, taus, side="right") - 1
        n_paired += int(ok.sum())
        n_missed += int((~ok).sum())
        n_in_time += int((proc[m[ok]] == latest[ok]).sum())
        stale_sum += int((taus[ok] - step[ok]).sum())
        per_seq.append((taus, step))
    info = {"protocol": "streaming", "n_paired_images": n_paired, "n_missed_images": n_missed,
            "in_time": (n_in_time / n_paired) if n_paired else 0.0,
            "mean_staleness_us": (stale_sum / n_paired) if n_paired else float("nan"),
            "n_steps": n_steps, "n_processed_steps": n_processed, "n_skipped_steps": n_steps - n_processed,
            "step_grid": rules, "gt_grid": gt_rules}
    return _assemble(names, preds, labs, per_seq, tol, info)
