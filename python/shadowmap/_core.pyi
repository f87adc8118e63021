# Hand-checked stub of the Rust extension `shadowmap._core`.
from collections.abc import Sequence
from os import PathLike

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
SHADOW_JOINTS: list[str]
TEACHNET_JOINTS: list[str]
FINGERS: list[str]
SHADOW_HAND_URDF: str

class ShadowmapError(ValueError): ...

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
        axis: tuple[float, float, float] = (0.0, 0.0, 1.0),
        frame: str | None = None,
    ) -> NDArray[np.float64]: ...
