"""Streaming evaluation at availability time (docs/CONTRACTS.md "Streaming evaluation").

    from chronofuse.eval import evaluate_streaming
    res = evaluate_streaming(predictions, labels, horizon_us=33333)      # fixed horizon Δ (0 = zero delay)
    res = evaluate_streaming(predictions, labels, protocol="streaming",
                             runtimes=RuntimeModel("normal", 30000, 5000))  # measured-latency protocol
    res["sAP"], res["sAP50"], res["sAP75"], res["per_class"]             # percent

Pairing rules: `chronofuse.eval.pairing`; worker schedule: `chronofuse.eval.streaming`; COCO conventions:
`chronofuse.eval.coco`; motion groups and recovery fraction: `chronofuse.eval.motion`; sequence-bootstrap intervals
from per-image COCO matches (`coco_matches` → `resample_draws` → `replicate_aps` → `percentile_ci`):
`chronofuse.eval.bootstrap`; the category ids a pairing is scored on: `class_ids_of`.
"""

from chronofuse.eval.api import (
                                 EvalConfig,
                                 apply_filters,
                                 class_ids_of,
                                 coco_datasets_of,
                                 evaluate_streaming,
                                 format_markdown,
                                 make_pairs,
)
from chronofuse.eval.bootstrap import Matches, coco_matches, percentile_ci, replicate_aps, resample_draws
from chronofuse.eval.coco import CocoResult, build_coco_datasets, coco_metrics, run_cocoeval
from chronofuse.eval.motion import displacements, motion_group_ap, recovery_fraction, split_groups
from chronofuse.eval.pairing import Pairs, pair_fixed_horizon, pair_streaming
from chronofuse.eval.streaming import RuntimeModel, simulate_worker
from chronofuse.eval.targeted import targeted_frames, targeted_inputs, targeted_sap
from chronofuse.eval.tuning import tune_kalman

__all__ = ["CocoResult", "EvalConfig", "Matches", "Pairs", "RuntimeModel", "apply_filters", "build_coco_datasets",
           "class_ids_of", "coco_datasets_of", "coco_matches", "coco_metrics", "displacements", "evaluate_streaming",
           "format_markdown", "make_pairs", "motion_group_ap", "pair_fixed_horizon", "pair_streaming", "percentile_ci",
           "recovery_fraction", "replicate_aps", "resample_draws", "run_cocoeval", "simulate_worker", "split_groups",
           "targeted_frames", "targeted_inputs", "targeted_sap", "tune_kalman"]
