"""Motion groups (AP per how far objects move over Δ) and the recovery fraction.

Displacement of a ground-truth box b at time τ (track id i, sequence s) over Δ:

    d = ‖c(b) − c(b′)‖₂ / sqrt(w(b)·h(b))

where b′ is the box of the same track i in the same sequence at the label time nearest to τ − Δ (within half the
median label spacing of that sequence, independent of the pairing tolerance), c = box centre and sqrt(w·h) the
box scale at τ (px / px, dimensionless; w·h floored at 1e-12). Boxes whose track has no box at τ − Δ (new objects,
or τ − Δ before the first label), or whose track id is not unique in either frame (e.g. datasets without track
ids), have no displacement and belong to no group.

Groups: the boxes with a displacement are sorted by d (stable) and split into `n_groups` (default 3: slow, medium,
fast) of equal cardinality (``numpy.array_split``: sizes differ by at most one). AP per group g is computed by
COCOeval with COCO's own ignore mechanism (the one behind AP_small/medium/large): ground truth outside g is
ignored; a detection is attributed to the same-image, same-class ground-truth box it overlaps most (IoU > 0) and
is ignored when unmatched and attributed to a box outside g; a detection overlapping no ground truth at all is a
false positive in every group.
"""

from __future__ import annotations

import numpy as np

from chronofuse.eval.coco import build_coco_datasets, run_cocoeval
from chronofuse.eval.pairing import Pairs
from chronofuse.timegrid import half_spacing, nearest_index

GROUP_NAMES3 = ("slow", "medium", "fast")


def _centers(b: np.ndarray) -> np.ndarray:
    return np.stack([b["x"].astype(np.float64) + 0.5 * b["w"], b["y"].astype(np.float64) + 0.5 * b["h"]], axis=1)


def displacements(pairs: Pairs, labels: dict[str, np.ndarray], motion_horizon_us: int) -> np.ndarray:
    """Box-normalised displacement of every ground-truth row of `pairs` over `motion_horizon_us` (nan if none)."""
    out = np.full(pairs.gt.size, np.nan)
    gseq = pairs.img_seq[pairs.gt_img] if pairs.gt.size else np.zeros(0, np.int64)
    for s, name in enumerate(pairs.sequences):
        sel = np.flatnonzero(gseq == s)
        lab = labels.get(name)
        if sel.size == 0 or lab is None or lab.size == 0:
            continue
        times = np.unique(lab["t"])
        g = pairs.gt[sel]
        target = g["t"] - int(motion_horizon_us)
        k = nearest_index(times, target, half_spacing(times))
        # label rows keyed by (track, time index)
        lab_k = np.searchsorted(times, lab["t"])
        n_t = np.int64(times.size + 1)
        keys = lab["track_id"].astype(np.int64) * n_t + lab_k
        order = np.argsort(keys, kind="stable")
        skeys = keys[order]
        q = g["track_id"].astype(np.int64) * n_t + np.maximum(k, 0)
        pos = np.searchsorted(skeys, q, side="left")
        end = np.searchsorted(skeys, q, side="right")
        cur_key = g["track_id"].astype(np.int64) * n_t + np.searchsorted(times, g["t"])
        cur_n = np.searchsorted(skeys, cur_key, side="right") - np.searchsorted(skeys, cur_key, side="left")
        # exactly one box of the track at both times (track ids repeated within a frame are ambiguous: no group)
        hit = (k >= 0) & (end - pos == 1) & (cur_n == 1)
        prev = lab[order[pos[hit]]]
        cur = g[hit]
        d = np.linalg.norm(_centers(cur) - _centers(prev), axis=1)
        scale = np.sqrt(np.maximum(cur["w"].astype(np.float64) * cur["h"], 1e-12))
        out[sel[hit]] = d / scale
    return out


def split_groups(disp: np.ndarray, n_groups: int = 3) -> np.ndarray:
    """Group index (0 = slowest) of each row, −1 where `disp` is nan; equal cardinality by rank."""
    grp = np.full(disp.size, -1, dtype=np.int64)
    valid = np.flatnonzero(np.isfinite(disp))
    order = valid[np.argsort(disp[valid], kind="stable")]
    for g, part in enumerate(np.array_split(order, n_groups)):
        grp[part] = g
    return grp


def _attribute(pairs: Pairs) -> np.ndarray:
    """Index of the same-image same-class ground-truth row each detection overlaps most (IoU > 0), −1 if none."""
    nd = pairs.dt.size
    out = np.full(nd, -1, dtype=np.int64)
    if nd == 0 or pairs.gt.size == 0:
        return out
    ncls = np.int64(max(int(pairs.gt["class_id"].max()), int(pairs.dt["class_id"].max())) + 1)
    gkey = pairs.gt_img * ncls + pairs.gt["class_id"].astype(np.int64)
    gorder = np.argsort(gkey, kind="stable")
    sg = gkey[gorder]
    dkey = pairs.dt_img * ncls + pairs.dt["class_id"].astype(np.int64)
    lo = np.searchsorted(sg, dkey, side="left")
    hi = np.searchsorted(sg, dkey, side="right")
    cnt = hi - lo
    di = np.repeat(np.arange(nd), cnt)
    first = np.cumsum(cnt) - cnt
    gi = gorder[np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - np.repeat(first, cnt))]
    if di.size == 0:
        return out
    d, g = pairs.dt[di], pairs.gt[gi]
    f = np.float64
    ix = np.maximum(0.0, np.minimum(d["x"].astype(f) + d["w"], g["x"].astype(f) + g["w"]) - np.maximum(d["x"], g["x"]))
    iy = np.maximum(0.0, np.minimum(d["y"].astype(f) + d["h"], g["y"].astype(f) + g["h"]) - np.maximum(d["y"], g["y"]))
    inter = ix * iy
    union = d["w"].astype(f) * d["h"] + g["w"].astype(f) * g["h"] - inter
    iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    # best per detection: sort by (det, -iou) and take the first of each det
    o = np.lexsort((-iou, di))
    di_s, gi_s, iou_s = di[o], gi[o], iou[o]
    firsts = np.flatnonzero(np.r_[True, di_s[1:] != di_s[:-1]])
    best = firsts[iou_s[firsts] > 0]
    out[di_s[best]] = gi_s[best]
    return out


def motion_group_ap(pairs: Pairs, labels: dict[str, np.ndarray], motion_horizon_us: int, class_ids: list[int],
                    n_groups: int = 3, engine: str = "faster") -> dict:
    """sAP (percent) per motion group; see the module docstring for the definition."""
    disp = displacements(pairs, labels, motion_horizon_us)
    grp = split_groups(disp, n_groups)
    owner = _attribute(pairs)
    names = GROUP_NAMES3 if n_groups == 3 else tuple(f"group{g}" for g in range(n_groups))
    groups = []
    gx = np.stack([pairs.gt[f] for f in ("x", "y", "w", "h")], axis=1) if pairs.gt.size else np.zeros((0, 4))
    dx = np.stack([pairs.dt[f] for f in ("x", "y", "w", "h")], axis=1) if pairs.dt.size else np.zeros((0, 4))
    for g in range(n_groups):
        in_g = grp == g
        n = int(in_g.sum())
        entry = {"name": names[g], "n_gt": n,
                 "displacement_min": float(disp[in_g].min()) if n else None,
                 "displacement_max": float(disp[in_g].max()) if n else None,
                 "sAP": None, "sAP50": None}
        if n:
            gt_area = in_g.astype(np.float64)
            dt_area = np.where(owner >= 0, in_g[np.maximum(owner, 0)] if in_g.size else False, True).astype(np.float64)
            gt, dt = build_coco_datasets(gx, pairs.gt["class_id"], pairs.gt_img + 1, dx, pairs.dt["class_id"],
                                         pairs.dt_img + 1, pairs.dt["class_confidence"], pairs.img_id, class_ids,
                                         gt_area=gt_area, dt_area=dt_area)
            res = run_cocoeval(gt, dt, engine, area_ranges=[("all", 0.0, 1e10), ("group", 0.5, 1.5)])
            ap, ap50 = res.area_ap(1), res.area_ap(1, iou=0.5)
            entry["sAP"] = None if np.isnan(ap) else 100.0 * ap
            entry["sAP50"] = None if np.isnan(ap50) else 100.0 * ap50
        groups.append(entry)
    return {"motion_horizon_us": int(motion_horizon_us), "n_without_history": int((grp < 0).sum()),
            "definition": "d = |c(t) - c(t - D)| / sqrt(w h) at t, same track; equal-cardinality rank groups",
            "groups": groups}


def recovery_fraction(sap_method: float, sap_rvt_at_horizon: float, sap_rvt_at_zero: float) -> float:
    """(sAP_m − sAP_rvt@Δ) / (sAP_rvt@0 − sAP_rvt@Δ): 0 = no better than the stale detector, 1 = as good as a
    zero-latency detector. nan when the denominator is 0 (no latency gap to recover)."""
    den = float(sap_rvt_at_zero) - float(sap_rvt_at_horizon)
    if den == 0.0:
        return float("nan")
    return (float(sap_method) - float(sap_rvt_at_horizon)) / den
