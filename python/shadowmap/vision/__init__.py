"""Perception: cameras, hand location, crop geometry, depth normalisation,
augmentation, and the teleop loop's hand tracker.

Layering: this package uses only ``shadowmap._core``, ``shadowmap.spec``,
NumPy and OpenCV; data sources, dataset builds, training and teleop build on it.
The crop definition and the cameras come from ``shadowmap.spec``.
"""

from .._core import Camera
from .augment import augment, augment_batch, rolled, rolled_copies
from .camera import BIGHAND_INTRINSICS, TEACHNET_INTRINSICS, Intrinsics
from .crop import (
    DEFAULT_CROP,
    CropSpec,
    crop_depth,
    crop_depths,
    crop_from_keypoints,
    crop_pixels,
    crop_window,
    keypoint_center,
    view_ratios,
)
from .locate import locate_hand
from .normalise import BACKGROUND, normalize_depth
from .tracker import HandTracker, hand_crop

__all__ = [
    "BACKGROUND",
    "BIGHAND_INTRINSICS",
    "DEFAULT_CROP",
    "TEACHNET_INTRINSICS",
    "Camera",
    "CropSpec",
    "HandTracker",
    "Intrinsics",
    "augment",
    "augment_batch",
    "crop_depth",
    "crop_depths",
    "crop_from_keypoints",
    "crop_pixels",
    "crop_window",
    "hand_crop",
    "keypoint_center",
    "locate_hand",
    "normalize_depth",
    "rolled",
    "rolled_copies",
    "view_ratios",
]
