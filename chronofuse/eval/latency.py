"""End-to-end latency profile of a detector over real sequence steps (the paper's Table 2 split).

Per step (wall clock, CUDA-synchronised, from `chronofuse.inference.predict_sequence`):
representation = event read + stacked histogram + tensor upload; inference = the recurrent model step;
decoding + NMS = box decoding, NMS and conversion to BBOX_DTYPE; end-to-end = their sum.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from chronofuse.errors import InputError

PARTS = (("representation", "repr_ms"), ("inference", "inference_ms"), ("decoding_nms", "postprocess_ms"))


def summarize_ms(values: np.ndarray) -> dict[str, float]:
    """mean / median / P90 / P95 / min / max (ms) of `values`."""
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "median": float(np.median(v)), "p90": float(np.percentile(v, 90)),
            "p95": float(np.percentile(v, 95)), "min": float(v.min()), "max": float(v.max())}


def profile_latency(model: Any, sequences: list, data_cfg: Any, min_steps: int = 500, warmup: int = 10,
                    device: str = "cpu", conf_threshold: float = 0.1, nms_threshold: float = 0.45,
                    max_passes: int = 100) -> dict[str, Any]:
    """Run `model` causally over `sequences` (cycled if needed) until ``warmup + min_steps`` steps are timed.

    The first `warmup` steps are discarded. Returns {"n_steps", "warmup", part: summary (ms), "end_to_end": ...}.
    """
    from chronofuse.inference import predict_sequence

    if min_steps < 1 or warmup < 0:
        raise InputError("need min_steps >= 1 and warmup >= 0")
    rows: list[dict] = []
    passes = 0
    while len(rows) < warmup + min_steps:
        if passes >= max_passes:
            raise InputError(f"only {len(rows)} steps in {passes} passes over the data; need {warmup + min_steps}")
        before = len(rows)
        for s in sequences:
            predict_sequence(model, s, data_cfg, conf_threshold=conf_threshold, nms_threshold=nms_threshold,
                             device=device, timings=rows)
            if len(rows) >= warmup + min_steps:
                break
        if len(rows) == before:
            raise InputError("the sequences have no steps (shorter than the first window?)")
        passes += 1
    rows = rows[warmup:]
    out: dict[str, Any] = {"n_steps": len(rows), "warmup": warmup, "passes": passes}
    total = np.zeros(len(rows))
    for name, key in PARTS:
        v = np.array([r[key] for r in rows])
        total += v
        out[name] = summarize_ms(v)
    out["end_to_end"] = summarize_ms(total)
    return out


def format_latency(profile: dict[str, Any]) -> str:
    """Markdown table of a `profile_latency` result."""
    lines = ["| part | mean ms | median ms | P90 ms | P95 ms |", "|---|---|---|---|---|"]
    for name in [p for p, _ in PARTS] + ["end_to_end"]:
        s = profile[name]
        lines.append(f"| {name} | {s['mean']:.3f} | {s['median']:.3f} | {s['p90']:.3f} | {s['p95']:.3f} |")
    return "\n".join(lines)
