"""COCO box metrics through a real COCO engine (faster-coco-eval by default, pycocotools as reference).

Nothing here matches boxes: we only build COCO-format ground truth / detection datasets from paired arrays and run
``COCOeval`` of the chosen engine (``iouType="bbox"``, default parameters: IoU .50:.05:.95, 101 recall points,
``maxDets = [1, 10, 100]``, areas small < 32² ≤ medium < 96² ≤ large).

Conventions (identical for both engines, so their numbers agree to float rounding):

* one COCO *image* per ``image_id`` in `image_ids` (frames with ground truth but no detection, and frames with
  detections but no ground truth, are images like any other);
* ground-truth ``area = w·h`` (set explicitly, float64 of the float32 box), ``iscrowd = 0``;
* detection ``area = w·h`` (what ``COCO.loadRes`` would set), ``score = class_confidence``;
* ``maxDets`` is applied by COCOeval per (image, category) pair — COCOeval's `evaluateImg` runs per image *and*
  category and keeps the `maxDet` highest-scoring detections of that pair. This is pycocotools' actual behaviour
  (not a cap of 100 per image across categories) and we keep it: no detection is dropped before COCOeval.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass

import numpy as np

from chronofuse.errors import InputError

ENGINES = ("faster", "pycocotools")

#: names of COCOeval.stats[0:12] (pycocotools order)
STAT_NAMES = ("AP", "AP50", "AP75", "AP_small", "AP_medium", "AP_large",
              "AR1", "AR10", "AR100", "AR_small", "AR_medium", "AR_large")


@dataclass
class CocoResult:
    """Raw COCOeval output.

    Attributes:
        stats: the 12 summary numbers of ``COCOeval.stats`` (fractions; −1 where undefined), see `STAT_NAMES`.
        precision: ``eval["precision"]``, shape (T iou, R recall, K classes, A areas, M maxDets).
        recall: ``eval["recall"]``, shape (T, K, A, M).
        class_ids: category ids, in the order of the K axis.
        area_labels: labels of the A axis.
    """

    stats: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    class_ids: list[int]
    area_labels: list[str]

    def class_ap(self, k: int, iou: float | None = None, area: int = 0) -> float:
        """AP (fraction, nan if undefined) of class index `k` at one IoU threshold or averaged over all."""
        p = self.precision[:, :, k, area, -1]
        if iou is not None:
            p = p[int(round((iou - 0.5) / 0.05))]
        v = p[p > -1]
        return float(np.mean(v)) if v.size else float("nan")

    def area_ap(self, area: int, iou: float | None = None) -> float:
        """AP (fraction, nan if undefined) over all classes for area range index `area` (COCO `_summarize`)."""
        p = self.precision[:, :, :, area, -1]
        if iou is not None:
            p = p[int(round((iou - 0.5) / 0.05))]
        v = p[p > -1]
        return float(np.mean(v)) if v.size else float("nan")


def build_coco_datasets(gt_xywh: np.ndarray, gt_class: np.ndarray, gt_image: np.ndarray,
                        dt_xywh: np.ndarray, dt_class: np.ndarray, dt_image: np.ndarray, dt_score: np.ndarray,
                        image_ids: np.ndarray, class_ids: list[int] | np.ndarray,
                        gt_area: np.ndarray | None = None, dt_area: np.ndarray | None = None) -> tuple[dict, dict]:
    """COCO-format ground-truth and detection dicts (``images``, ``annotations``, ``categories``).

    Args:
        gt_xywh, dt_xywh: (N, 4) boxes, x, y top-left, w, h in px.
        gt_class, dt_class: category ids; gt_image, dt_image: image ids (ints ≥ 1 recommended).
        dt_score: detection scores.
        image_ids: every image of the evaluation (including images without any box).
        class_ids: every category id.
        gt_area, dt_area: override of the ``area`` field (default ``w·h``); used for motion groups.

    Annotation ids are 1-based (id 0 means "unmatched" inside COCOeval).
    """
    gb = np.asarray(gt_xywh, dtype=np.float64).reshape(-1, 4)
    db = np.asarray(dt_xywh, dtype=np.float64).reshape(-1, 4)
    ga = gb[:, 2] * gb[:, 3] if gt_area is None else np.asarray(gt_area, dtype=np.float64)
    da = db[:, 2] * db[:, 3] if dt_area is None else np.asarray(dt_area, dtype=np.float64)
    images = [{"id": int(i)} for i in np.asarray(image_ids).tolist()]
    cats = [{"id": int(c), "name": str(int(c))} for c in np.asarray(class_ids).tolist()]
    gts = [{"id": i + 1, "image_id": im, "category_id": c, "bbox": b, "area": a, "iscrowd": 0}
           for i, (im, c, b, a) in enumerate(zip(np.asarray(gt_image).tolist(), np.asarray(gt_class).tolist(),
                                                 gb.tolist(), ga.tolist()))]
    dts = [{"id": i + 1, "image_id": im, "category_id": c, "bbox": b, "area": a, "score": s, "iscrowd": 0}
           for i, (im, c, b, a, s) in enumerate(zip(np.asarray(dt_image).tolist(), np.asarray(dt_class).tolist(),
                                                    db.tolist(), da.tolist(),
                                                    np.asarray(dt_score, dtype=np.float64).tolist()))]
    return ({"images": images, "annotations": gts, "categories": cats},
            {"images": list(images), "annotations": dts, "categories": list(cats)})


def make_cocoeval(gt: dict, dt: dict, engine: str = "faster"):
    """A ``COCOeval(bbox)`` of `engine` over COCO dicts from `build_coco_datasets`, every image and category of
    `gt` selected (call ``evaluate()`` / ``accumulate()`` on it; engines print, so wrap calls in a stdout sink)."""
    if engine not in ENGINES:
        raise InputError(f"unknown COCO engine {engine!r} (known: {', '.join(ENGINES)})")
    if engine == "faster":
        from faster_coco_eval import COCO
        from faster_coco_eval import COCOeval_faster as COCOeval

        def _quiet(*_a, **_k):
            return None
        cg, cd = COCO(print_function=_quiet), COCO(print_function=_quiet)
        kwargs = {"print_function": _quiet}
    else:
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval
        cg, cd = COCO(), COCO()
        kwargs = {}
    with contextlib.redirect_stdout(io.StringIO()):
        cg.dataset = gt
        cg.createIndex()
        cd.dataset = dt
        cd.createIndex()
        ev = COCOeval(cg, cd, "bbox", **kwargs)
    ev.params.imgIds = [im["id"] for im in gt["images"]]
    ev.params.catIds = [c["id"] for c in gt["categories"]]
    return ev


def run_cocoeval(gt: dict, dt: dict, engine: str = "faster",
                 area_ranges: list[tuple[str, float, float]] | None = None) -> CocoResult:
    """Run ``COCOeval(bbox)`` of `engine` on COCO dicts from `build_coco_datasets`.

    `area_ranges` replaces COCO's (all, small, medium, large) ranges by ``[(label, lo, hi), ...]`` (inclusive bounds,
    as COCOeval); then `stats` are not computed (all nan) and AP per range is read from `precision`.
    """
    ev = make_cocoeval(gt, dt, engine)   # (checks the engine name first)
    if not gt["images"]:
        raise InputError("no images to evaluate (no ground-truth frames after pairing and filtering)")
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink):
        if area_ranges is not None:
            ev.params.areaRng = [[float(lo), float(hi)] for _, lo, hi in area_ranges]
            ev.params.areaRngLbl = [str(lbl) for lbl, _, _ in area_ranges]
        ev.evaluate()
        ev.accumulate()
        if area_ranges is None:
            ev.summarize()
            stats = np.asarray(ev.stats, dtype=np.float64)[:12]
        else:
            stats = np.full(12, np.nan)
    return CocoResult(stats=stats, precision=np.asarray(ev.eval["precision"], dtype=np.float64),
                      recall=np.asarray(ev.eval["recall"], dtype=np.float64),
                      class_ids=[c["id"] for c in gt["categories"]],
                      area_labels=list(ev.params.areaRngLbl))


def coco_metrics(gt_xywh: np.ndarray, gt_class: np.ndarray, gt_image: np.ndarray,
                 dt_xywh: np.ndarray, dt_class: np.ndarray, dt_image: np.ndarray, dt_score: np.ndarray,
                 image_ids: np.ndarray, class_ids: list[int] | np.ndarray, engine: str = "faster") -> CocoResult:
    """COCO bbox metrics of paired arrays (see `build_coco_datasets` for the arguments)."""
    gt, dt = build_coco_datasets(gt_xywh, gt_class, gt_image, dt_xywh, dt_class, dt_image, dt_score,
                                 image_ids, class_ids)
    return run_cocoeval(gt, dt, engine)
