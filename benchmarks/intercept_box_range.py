"""How far off is the range a pursuer reads from a *learned* detector's box? Measured on pursuit rollouts.

The pursuer turns a box into a range with the target's bounding-sphere radius r (`simbench.envs.intercept_world.
range_from_box`: d = r / sin(atan(max(w, h) / 2 / fx))), exact for the oracle's bounding-sphere box. A learned
detector is trained on the rollouts' tight segmentation boxes (`labels.npy`), which for a quadcopter seen from the
side are flatter (h/w ≈ 0.4) and narrower than that sphere's, so the same formula on them overestimates the range.
This script measures it on the labels themselves (the boxes a perfect detector would output): per label whose box
does not touch the image border, range from the box over the true camera–target distance from `states.npy`, and
the box's aspect ratio h/w; per speed folder, the 10th / 50th / 90th percentiles. The radius is each object's
``radius_m`` in the sequence's ``meta.json``. Writes ``box_range.md`` / ``box_range.json`` to ``--out``.

    .venv/bin/python benchmarks/intercept_box_range.py --data DATA_ROOT/train-… --out results/intercept/box_range

(``DATA_ROOT/train-…``: the training rollouts ``simbench robustness --preset intercept`` generates.)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from chronofuse.fileio import atomic_write_bytes, atomic_write_json


def sequence_ratios(seq: Path) -> tuple[list[float], list[float]]:
    """(range-from-box / true range, h/w) of every label of the rollout sequence `seq` clear of the border."""
    from simbench.envs.intercept_world import range_from_box

    meta = json.loads((seq / "meta.json").read_text())
    intr = meta["camera"]["intrinsics"]
    fx, W, H = float(intr["fx"]), int(intr["width"]), int(intr["height"])
    radius = {int(o["track_id"]): float(o["radius_m"]) for o in meta["objects"]}
    labels, states = np.load(seq / "labels.npy"), np.load(seq / "states.npy")
    row = {int(t): i for i, t in enumerate(states["t"])}
    ratio, aspect = [], []
    for lab in labels:
        i = row.get(int(lab["t"]))
        x, y, w, h = (float(lab[k]) for k in ("x", "y", "w", "h"))
        if i is None or x <= 0 or y <= 0 or x + w >= W - 1 or y + h >= H - 1 or w <= 0 or h <= 0:
            continue
        true = float(np.linalg.norm(states["target_position_m"][i] - states["cam_position_m"][i]))
        ratio.append(range_from_box(w, h, radius[int(lab["track_id"])], fx) / true)
        aspect.append(h / w)
    return ratio, aspect


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="a rollout dataset (speed_<k>x/<split>/seq_*)")
    ap.add_argument("--split", default="train")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    speeds = sorted(p for p in a.data.glob("speed_*x") if (p / a.split).is_dir())
    if not speeds:
        print(f"intercept_box_range: no speed_<k>x/{a.split} under {a.data}", file=sys.stderr)
        return 2
    rows = []
    for sp in speeds:
        ratio, aspect = [], []
        for seq in sorted((sp / a.split).glob("seq_*")):
            r, asp = sequence_ratios(seq)
            ratio += r
            aspect += asp
        if not ratio:
            continue
        q = np.percentile(ratio, [10, 50, 90])
        rows.append({"speed": sp.name, "labels": len(ratio), "range_ratio_p10_p50_p90": [float(v) for v in q],
                     "aspect_h_over_w_median": float(np.median(aspect))})
    lines = ["# Range from a tight box, as a pursuer reads it", "",
             f"Command: `.venv/bin/python benchmarks/intercept_box_range.py --data DATA_ROOT/{a.data.name} "
             f"--split {a.split} --out {a.out}` (module docstring; DATA_ROOT: the data root of `simbench robustness "
             "--preset intercept`). Labels clear of the image border.", "",
             "| speed | labels | range from box / true range, P10 / P50 / P90 | box h/w (median) |",
             "|---|---|---|---|"]
    for r in rows:
        p = r["range_ratio_p10_p50_p90"]
        lines.append(f"| {r['speed']} | {r['labels']} | {p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} "
                     f"| {r['aspect_h_over_w_median']:.2f} |")
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(a.out / "box_range.json", {"data": a.data.name, "split": a.split, "rows": rows})
    atomic_write_bytes(a.out / "box_range.md", ("\n".join(lines) + "\n").encode())
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
