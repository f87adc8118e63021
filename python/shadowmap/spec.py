# --- crop and cameras ---
# The hand crop and the cameras, defined once: shadowmap.vision, dataset builds,
# training and teleop read them from here.
import json
from types import MappingProxyType
from typing import NamedTuple

from ._core import TEACHNET_VIEWS_JSON


class Crop(NamedTuple):
    """The hand crop: a metric cube around the hand, resampled to ``size`` x ``size``."""

    size: int  # pixels: the network's input side (TeachNet's 100)
    cube_mm: float  # side of the cube (DeepPrior++'s 250 mm)


#: The one crop definition: dataset builds, training and teleop all use it.
CROP = Crop(size=100, cube_mm=250.0)


class Pinhole(NamedTuple):
    """Pinhole intrinsics: focal lengths and principal point (pixels), image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


#: The depth sensors hand images come from, by name.
SENSORS = MappingProxyType(
    {
        # BigHand2.2M's depth camera (docs/reference.md section 4).
        "bighand": Pinhole(475.065948, 475.065857, 315.944855, 245.287079, 640, 480),
    }
)

#: Named camera sets (JSON documents, format in ``shadowmap.render``). Their one
#: source is ``assets/cameras/*.json``, compiled into ``_core``.
CAMERA_SETS = MappingProxyType({"teachnet": TEACHNET_VIEWS_JSON})


def camera_set(name: str) -> dict:
    """A fresh parsed copy of the named camera-set document."""
    if name not in CAMERA_SETS:
        raise ValueError(f"unknown camera set {name!r}; known: {sorted(CAMERA_SETS)}")
    return json.loads(CAMERA_SETS[name])


#: The camera set the robot views of every dataset build are rendered from.
ROBOT_VIEWS = "teachnet"
#: TeachNet's simulated depth camera: the intrinsics its camera set shares.
TEACHNET = Pinhole(**camera_set("teachnet")["intrinsics"])
