"""The synthetic class map (docs/CONTRACTS.md "Labels"): the one statement of the classes of simbench data and of
the default model head; every class list, id lookup and class count derives from it.

``SYNTHETIC_CLASSES[class_id]`` is the name of a class id; `SYNTHETIC_CLASS_IDS` is the inverse map and
`NUM_SYNTHETIC_CLASSES` the count.
"""

from __future__ import annotations

__all__ = ["NUM_SYNTHETIC_CLASSES", "SYNTHETIC_CLASSES", "SYNTHETIC_CLASS_IDS", "synthetic_class_map"]

#: class_id → name
SYNTHETIC_CLASSES: tuple[str, ...] = ("drone", "bird", "insect")
#: name → class_id
SYNTHETIC_CLASS_IDS: dict[str, int] = {name: i for i, name in enumerate(SYNTHETIC_CLASSES)}
#: number of synthetic classes (the default `num_classes` of a model)
NUM_SYNTHETIC_CLASSES: int = len(SYNTHETIC_CLASSES)


def synthetic_class_map() -> dict[str, str]:
    """``{"0": "drone", …}``: the ``class_map`` of a dataset.json (JSON keys are strings)."""
    return {str(i): name for i, name in enumerate(SYNTHETIC_CLASSES)}
