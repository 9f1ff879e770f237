"""Semantic segmentation of the RGB camera into super-classes, and the floor confidence it yields."""

from semantic_exploration.perception.segmentation import (
    ASPP,
    FLOOR_CLASS,
    SegmentationNet,
    build_segmenter,
    floor_confidence,
    predicted_classes,
    predicted_floor,
    rgb_to_input,
)

__all__ = [
    "ASPP",
    "FLOOR_CLASS",
    "SegmentationNet",
    "build_segmenter",
    "floor_confidence",
    "predicted_classes",
    "predicted_floor",
    "rgb_to_input",
]
