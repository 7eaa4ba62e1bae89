"""Fixed-horizon scoring on the ground-truth frames the prediction steps target.

A step t_k targets the label-grid frame nearest t_k + Δ (within half a label period; none after the sequence end).
Scoring only those frames keeps a 60 Hz label grid with 30 Hz steps at one image per step, so frames between steps
are not counted as misses of every method. Used by the study's test scores and by validation sAP during training,
so a checkpoint is chosen on the metric it is reported with.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from chronofuse.eval.api import evaluate_streaming
from chronofuse.timegrid import half_spacing, nearest_index

#: the keys of `targeted_sap`'s result
SCORE_KEYS = ("sAP", "sAP50", "sAP75", "AP_small", "AP_medium", "AP_large", "AR100", "per_class", "n_images", "n_gt",
              "n_pred")


def targeted_frames(label_times: dict[str, np.ndarray], steps: dict[str, np.ndarray], horizon_us: int
                    ) -> dict[str, np.ndarray]:
    """Per sequence, the label-grid times (µs) nearest t_k + `horizon_us` for every step t_k (within half a label
    period), unique and sorted."""
    out = {}
    for name, grid in label_times.items():
        grid = np.asarray(grid, np.int64)
        q = np.asarray(steps[name], np.int64) + int(horizon_us)
        if grid.size == 0 or q.size == 0:
            out[name] = np.zeros(0, np.int64)
            continue
        i = nearest_index(grid, q, half_spacing(grid) if grid.size > 1 else 1)
        out[name] = np.unique(grid[i[i >= 0]])
    return out


def half_period(label_times: dict[str, np.ndarray]) -> int:
    """Half the shortest median label period over the sequences (µs; 0 without a period): the pairing
    tolerance."""
    d = [half_spacing(g) for g in label_times.values() if len(g) > 1]
    return min(d) if d else 0


def targeted_inputs(labels: dict[str, np.ndarray], label_times: dict[str, np.ndarray],
                    steps: dict[str, np.ndarray], horizon_us: int, class_names: tuple[str, ...] | None
                    ) -> dict[str, Any]:
    """Keyword arguments of `evaluate_streaming` (``labels`` included) that score only the `targeted_frames`."""
    times = targeted_frames(label_times, steps, horizon_us)
    labs = {n: b[np.isin(b["t"], times[n])] for n, b in labels.items()}
    return {"labels": labs, "label_times": times, "step_times": steps, "class_names": class_names,
            "tolerance_us": half_period(label_times)}


def targeted_sap(preds: dict[str, np.ndarray], labels: dict[str, np.ndarray], label_times: dict[str, np.ndarray],
                 steps: dict[str, np.ndarray], horizon_us: int, class_names: tuple[str, ...] | None = None
                 ) -> dict[str, Any]:
    """Fixed-horizon sAP (percent; `SCORE_KEYS`) of `preds` against ground truth at t_k + `horizon_us` on the
    `targeted_frames`."""
    kw = targeted_inputs(labels, label_times, steps, horizon_us, class_names)
    res = evaluate_streaming(preds, kw.pop("labels"), horizon_us=horizon_us, **kw)
    return {k: res[k] for k in SCORE_KEYS if k in res}
