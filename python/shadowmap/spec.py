"""Every Shadow hand and BigHand fact, read once from the Rust core.

The facts live in ``rust/src/spec.rs`` and cross the binding once as
``_core.SPEC``; the rest of the package takes joint orders, fingers,
keypoints, the BigHand skeleton, the wrist and the distal coupling from here.
This module imports only ``_core``, so any layer may import it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

from . import _core
from ._core import TEACHNET_VIEWS_JSON

_S = _core.SPEC

# --- Shadow hand ---
#: Canonical joint order of the whole project (24 joints).
JOINT_NAMES: tuple[str, ...] = tuple(_S["shadow_joints"])
#: Output order of the released TeachNet network (22 joints, no wrist).
TEACHNET_JOINTS: tuple[str, ...] = tuple(_S["teachnet_joints"])
#: Finger link prefixes, thumb last.
FINGERS: tuple[str, ...] = tuple(_S["fingers"])
#: Keypoint kinds per finger and the link suffix whose origin marks each.
KEYPOINT_KINDS: tuple[tuple[str, str], ...] = tuple((k, link) for k, link in _S["keypoint_kinds"])
#: The 20 named keypoints (``ff_mcp``, ...), per finger MCP, PIP, DIP, TIP.
KEYPOINT_NAMES: tuple[str, ...] = tuple(n for n, _ in _S["keypoints"])
#: The Shadow link whose origin marks each keypoint.
KEYPOINT_LINKS: tuple[str, ...] = tuple(link for _, link in _S["keypoints"])
#: The wrist joints (WRJ2, WRJ1): the retargeter always holds them.
WRIST_JOINTS: tuple[str, ...] = tuple(_S["wrist_joints"])
#: Each finger's distal joint and its J2, ``(J1, J2)`` in ``FINGERS`` order.
DISTAL_JOINTS: tuple[tuple[str, str], ...] = tuple((a, b) for a, b in _S["distal_joints"])
#: ``(J1, J2)`` of the real hand's tendon-coupled fingers (FF, MF, RF, LF):
#: one tendon drives both and J1 <= J2. The thumb's joints are independent.
COUPLED: tuple[tuple[str, str], ...] = tuple((a, b) for a, b in _S["coupled_pairs"])
#: Per retargeting distal mode, the distal joints it does not solve:
#: ``"distal_angle"`` (held at that option) or ``"follows_j2"``
#: (``J1 = coupling_ratio * J2``). Unlisted J1s are solved.
HELD_JOINTS: Mapping[str, Mapping[str, str]] = MappingProxyType(
    {mode: MappingProxyType(dict(j)) for mode, j in _S["held_joints"].items()}
)
#: The distal modes (the ``distal`` retargeting option).
DISTAL_MODES: tuple[str, ...] = tuple(HELD_JOINTS)

# --- BigHand2.2M ---
#: Keypoint names in file order; the thumb's MCP/PIP/DIP are anatomically CMC/MCP/IP.
BIGHAND_JOINTS: tuple[str, ...] = tuple(_S["bighand_joints"])
#: The BigHand finger letter of each Shadow finger (``FINGERS`` order): I, M, R, P, T.
BIGHAND_FINGERS: tuple[str, ...] = tuple(_S["bighand_fingers"])
#: BigHand indices (MCP, PIP, DIP, TIP) per Shadow finger, ``FINGERS`` order.
BIGHAND_OF_FINGER: tuple[tuple[int, int, int, int], ...] = tuple(
    (a, b, c, d) for a, b, c, d in _S["bighand_of_finger"]
)
#: BigHand keypoints rigid with the palm (wrist, IMCP, MMCP, RMCP): the
#: points the fitted palm frame aligns.
BIGHAND_PALM: tuple[int, ...] = tuple(_S["bighand_palm"])

_JOINT = {n: i for i, n in enumerate(JOINT_NAMES)}
_BIGHAND = {n: i for i, n in enumerate(BIGHAND_JOINTS)}


def joint_index(name: str) -> int:
    """Index of a Shadow joint in ``JOINT_NAMES``; KeyError names the joint."""
    try:
        return _JOINT[name]
    except KeyError:
        raise KeyError(f"not a Shadow joint: {name!r}") from None


def joint_indices(names: Iterable[str]) -> list[int]:
    return [joint_index(n) for n in names]


def bighand_index(name: str) -> int:
    """Index of a BigHand keypoint in ``BIGHAND_JOINTS``; KeyError names it."""
    try:
        return _BIGHAND[name]
    except KeyError:
        raise KeyError(f"not a BigHand keypoint: {name!r}") from None


def bighand_indices(names: Iterable[str]) -> list[int]:
    return [bighand_index(n) for n in names]


# --- retargeting joint roles (values from the options) ---
def fixed_joints(distal: str, distal_angle: float, wrist: Sequence[float]) -> dict[str, float]:
    """The joints held under ``distal`` and their values: the wrist at
    ``wrist`` (WRJ2, WRJ1), held J1s at ``distal_angle``; canonical order."""
    fixed = {j: float(wrist[k]) for k, j in enumerate(WRIST_JOINTS)}
    held = HELD_JOINTS.get(distal, {})
    fixed.update({j: float(distal_angle) for j, r in held.items() if r == "distal_angle"})
    return fixed


def tied_joints(distal: str, coupling_ratio: float) -> dict[str, tuple[str, float]]:
    """Joints that follow another under ``distal``: ``{J1: (J2, ratio)}``, q[J1] = ratio * q[J2]."""
    j2 = dict(DISTAL_JOINTS)
    held = HELD_JOINTS.get(distal, {})
    return {j: (j2[j], float(coupling_ratio)) for j, r in held.items() if r == "follows_j2"}


def active_joints(distal: str) -> list[str]:
    """The joints solved under ``distal`` (canonical order): all but the wrist
    and the distal joints held or tied by the mode."""
    out = set(WRIST_JOINTS) | set(HELD_JOINTS.get(distal, {}))
    return [n for n in JOINT_NAMES if n not in out]


# --- crop and cameras ---
# The hand crop and the cameras, defined once: shadowmap.vision, dataset builds,
# training and teleop read them from here.


class Crop(NamedTuple):
    """The hand crop: a metric cube around the hand, resampled to ``size`` x ``size``."""

    size: int  # pixels: the network's input side (TeachNet's 100)
    cube_mm: float  # side of the cube (DeepPrior++'s 250 mm)


#: The one crop definition: dataset builds, training and teleop all use it.
CROP = Crop(size=int(_S["crop"]["size"]), cube_mm=float(_S["crop"]["cube_mm"]))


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

# --- the shipped model ---
#: The default model (`shadowmap teleop` without --model, `train --init bundled`);
#: how it is made: keypose.json beside it, docs/teachnet.md.
BUNDLED_MODEL = Path(__file__).resolve().parent / "models" / "keypose.onnx"
