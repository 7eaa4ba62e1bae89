"""ChronoFuse detectors: RVT recurrent encoder + YOLOX PAFPN/head, with the Cross-Time Fusion Module.

```python
from chronofuse.models import build_model, DetectorState, MODEL_SIZES, VARIANTS
model = build_model(size="nano", variant="chronofuse", num_classes=3)
outputs, state = model(x, state=None, is_first=None)     # x (B, 20, H, W) float
loss, parts = model.loss(outputs, targets, valid=None)
dets = model.postprocess(outputs, conf_threshold=0.1, nms_threshold=0.45, max_det=100)

rvt = from_rvt_state_dict(read_rvt_checkpoint("rvt-t.ckpt"), "tiny", partition_split_32=1)  # RVT's weights
```
"""

from __future__ import annotations

from chronofuse.classes import NUM_SYNTHETIC_CLASSES
from chronofuse.models.config import MODEL_SIZES, VARIANTS, ModelConfig, get_config
from chronofuse.models.detector import SCORE_MODES, Detector, DetectorState
from chronofuse.models.nms import batched_nms, box_iou_xyxy, nms
from chronofuse.models.rvt_import import from_rvt_state_dict, is_rvt_state_dict, read_rvt_checkpoint, to_rvt_state_dict

__all__ = ["MODEL_SIZES", "SCORE_MODES", "VARIANTS", "ModelConfig", "Detector", "DetectorState", "build_model",
           "count_parameters", "get_config", "nms", "batched_nms", "box_iou_xyxy",
           "from_rvt_state_dict", "is_rvt_state_dict", "read_rvt_checkpoint", "to_rvt_state_dict"]


def build_model(size: str = "nano", variant: str = "chronofuse", num_classes: int = NUM_SYNTHETIC_CLASSES,
                **overrides) -> Detector:
    """A detector of preset `size` (nano, tiny, small, base) and `variant` (rvt, ft-only, chronofuse,
    chronofuse-nores); `overrides` replace `ModelConfig` fields. ValueError on unknown names."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose from {sorted(VARIANTS)}")
    return Detector(get_config(size, num_classes, **overrides), variant=variant, size=size)


def count_parameters(module) -> int:
    """Number of trainable parameter values."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
