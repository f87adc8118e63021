# Hand-checked stub of the Rust extension `shadowmap._core`.
from collections.abc import Sequence
from os import PathLike
from typing import Any, Literal, TypedDict, final

import numpy as np
from numpy.typing import ArrayLike, NDArray
from typing_extensions import disjoint_base

__version__: str

__all__ = [
    "ShadowmapError",
    "__version__",
    "SPEC",
    "SHADOW_HAND_URDF",
    "HandModel",
    "SelfCollision",
    "Retargeter",
    "GoalSet",
    "retarget_defaults",
    "Camera",
    "render_shapes",
    "TEACHNET_VIEWS_JSON",
]

class _Crop(TypedDict):
    size: int
    cube_mm: float

class _Spec(TypedDict):
    """rust/src/spec.rs, read by shadowmap.spec."""

    shadow_joints: list[str]
    teachnet_joints: list[str]
    fingers: list[str]
    keypoint_kinds: list[tuple[str, str]]
    keypoints: list[tuple[str, str]]
    wrist_joints: list[str]
    distal_joints: list[tuple[str, str]]
    coupled_pairs: list[tuple[str, str]]
    held_joints: dict[str, dict[str, Literal["distal_angle", "follows_j2"]]]
    bighand_joints: list[str]
    bighand_fingers: list[str]
    bighand_of_finger: list[list[int]]
    bighand_palm: list[int]
    crop: _Crop

SPEC: _Spec
SHADOW_HAND_URDF: str

class ShadowmapError(ValueError): ...

# Limits (see rust/src/limits.rs): lengths, origins and scales in URDFs and
# scenes |x| <= 1e6 m; URDF elements nest at most 64 deep; one call's output
# (render_depth, render_shapes, link_positions/link_poses, retarget,
# robot_keypoints) at most 2 GiB, else ShadowmapError saying how to split it.
# Complex values are a TypeError wherever a real number or array is expected.

@disjoint_base
class HandModel:
    def __new__(
        cls,
        urdf: str | PathLike[str] | None = None,
        package_paths: Sequence[str | PathLike[str]] = ...,
    ) -> HandModel: ...
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def lower(self) -> NDArray[np.float64]: ...
    @property
    def upper(self) -> NDArray[np.float64]: ...
    @property
    def velocity(self) -> NDArray[np.float64]: ...  # rad/s per dof, URDF; 1.0 if undeclared
    @property
    def geometry_warnings(self) -> list[str]: ...
    @property
    def shadow_prefix(self) -> str | None: ...
    def link_positions(
        self, q: ArrayLike, links: str | Sequence[str], frame: str | None = None
    ) -> NDArray[np.float64]: ...
    def link_poses(
        self, q: ArrayLike, links: str | Sequence[str], frame: str | None = None
    ) -> NDArray[np.float64]: ...
    def jacobian(
        self, q: ArrayLike, link: str, frame: str | None = None
    ) -> NDArray[np.float64]: ...
    def direction_jacobian(
        self,
        q: ArrayLike,
        link: str,
        axis: tuple[float, float, float] = ...,  # (0.0, 0.0, 1.0)
        frame: str | None = None,
    ) -> NDArray[np.float64]: ...
    # Defined in rust/src/py/render.rs.
    def render_depth(
        self,
        q: ArrayLike,
        cameras: Camera | Sequence[Camera],
        *,
        crop: ArrayLike | None = None,
        cube: float | None = None,  # None: spec.CROP's cube, in m
        size: int | None = None,
        return_labels: bool = False,
        units: Literal["m", "mm"] = "m",
    ) -> NDArray[Any] | tuple[NDArray[Any], NDArray[np.int32]]: ...

def retarget_defaults() -> dict[str, Any]: ...

@final
class SelfCollision:
    def __new__(cls, hand: HandModel) -> SelfCollision: ...
    @property
    def pairs(self) -> list[tuple[str, str]]: ...
    @property
    def allowed(self) -> list[tuple[str, str]]: ...
    def min_distance(self, q: ArrayLike) -> float | NDArray[np.float64]: ...
    def contacts(
        self,
        q: ArrayLike,
        margin: float = ...,  # 0.0
    ) -> list[tuple[str, str, float]]: ...
    def make_safe(
        self,
        q: ArrayLike,
        margin: float | None = None,  # None: 0.5 mm (SafetyOptions::default)
        tolerance: float | None = None,
        max_iterations: int | None = None,
    ) -> tuple[Any, Any]: ...

@final
class Retargeter:
    def __new__(
        cls, hand: HandModel, collision: SelfCollision, options: dict[str, Any] | None = None
    ) -> Retargeter: ...
    def fresh(self) -> Retargeter: ...
    @property
    def goal_names(self) -> list[str]: ...
    @property
    def previous(self) -> NDArray[np.float64] | None: ...
    @previous.setter
    def previous(self, q: ArrayLike | None) -> None: ...
    def reset(self) -> None: ...
    # One stream: a call while another thread is in one raises RuntimeError.
    def retarget(
        self, bighand_joints: ArrayLike, return_diagnostics: bool = False, independent: bool = False
    ) -> Any: ...
    def palm_keypoints(self, bighand_joints: ArrayLike) -> NDArray[np.float64]: ...
    def goals(self, links: list[str], directions: list[bool], weights: list[float]) -> GoalSet: ...
    def solve(
        self,
        goals: GoalSet,
        targets: ArrayLike,
        frame: str = "palm",
        return_diagnostics: bool = False,
    ) -> Any: ...
    def robot_keypoints(self, q: ArrayLike) -> NDArray[np.float64]: ...

@final
class GoalSet:
    @property
    def names(self) -> list[str]: ...
    def __len__(self) -> int: ...

TEACHNET_VIEWS_JSON: str

@final
class Camera:
    # fx, fy in [1e-3, 1e8] px, |cx|, |cy| <= 1e8 px, sides 1..8192 px,
    # 0 < near < far <= 1e6 m, |position| <= 1e6 m.
    def __new__(
        cls,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        pose: ArrayLike | None = None,
        near: float = ...,  # 0.05
        far: float = ...,  # 3.0
    ) -> Camera: ...
    @classmethod
    def from_gazebo(
        cls,
        xyz: ArrayLike,
        rpy: ArrayLike,
        fx: float | None = None,  # None: TeachNet's camera (spec.TEACHNET)
        fy: float | None = None,
        cx: float | None = None,
        cy: float | None = None,
        width: int | None = None,
        height: int | None = None,
        near: float | None = None,
        far: float | None = None,
    ) -> Camera: ...
    @classmethod
    def from_opencv(
        cls,
        r: ArrayLike,
        t: ArrayLike,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        near: float = ...,  # 0.05
        far: float = ...,  # 3.0
    ) -> Camera: ...
    def crop(
        self,
        center: ArrayLike,
        cube: float | None = None,  # None: spec.CROP's cube, in m
        size: int | None = None,
    ) -> Camera: ...
    # Points at or behind the camera plane (z <= 0) raise ShadowmapError.
    def project(self, points: ArrayLike) -> NDArray[np.float64]: ...
    def back_project(self, uvz: ArrayLike) -> NDArray[np.float64]: ...
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def near(self) -> float: ...
    @property
    def far(self) -> float: ...
    @property
    def pose(self) -> NDArray[np.float64]: ...

def render_shapes(
    shapes: Sequence[tuple[str, ArrayLike, ArrayLike, int]],
    cameras: Camera | Sequence[Camera],
    *,
    return_labels: bool = False,
    units: Literal["m", "mm"] = "m",
) -> NDArray[Any] | tuple[NDArray[Any], NDArray[np.int32]]: ...
