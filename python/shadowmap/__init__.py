"""shadowmap: vision-based teleoperation of the Shadow Dexterous Hand.

A Rust core (kinematics, retargeting, collision, rendering) behind a small
typed Python API.
"""

from ._core import HandModel, ShadowmapError, __version__
from .hand import (
    FINGERS,
    JOINT_NAMES,
    KEYPOINT_LINKS,
    KEYPOINT_NAMES,
    TEACHNET_JOINT_NAMES,
    ShadowHand,
    from_teachnet,
    to_teachnet,
)
from .render import (
    Camera,
    load_cameras,
    random_views,
    render_shapes,
    save_depth_png,
    teachnet_views,
)
from .retarget import (
    BIGHAND_NAMES,
    RetargetDiagnostics,
    Retargeter,
    RetargetOptions,
    retarget,
)

__all__ = [
    "BIGHAND_NAMES",
    "Camera",
    "load_cameras",
    "random_views",
    "render_shapes",
    "save_depth_png",
    "teachnet_views",
    "FINGERS",
    "JOINT_NAMES",
    "KEYPOINT_LINKS",
    "KEYPOINT_NAMES",
    "TEACHNET_JOINT_NAMES",
    "HandModel",
    "RetargetDiagnostics",
    "RetargetOptions",
    "Retargeter",
    "ShadowHand",
    "ShadowmapError",
    "__version__",
    "from_teachnet",
    "retarget",
    "to_teachnet",
]
