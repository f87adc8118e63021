"""Self-collision queries, mixed into :class:`shadowmap.ShadowHand`."""

from __future__ import annotations

from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core


class CollisionMixin:
    """Self-collision of a hand model: true signed distances between link
    shapes (negative = penetration depth, metres), over every link pair that
    is not exempt (neighbours within two moving joints, and pairs already
    touching at the zero pose)."""

    @cached_property
    def collision_model(self) -> _core.SelfCollision:
        """The checked pairs and distance queries, built once per hand."""
        return _core.SelfCollision(self)  # type: ignore[arg-type]

    @property
    def collision_pairs(self) -> list[tuple[str, str]]:
        """The link pairs that are checked."""
        return self.collision_model.pairs

    @property
    def allowed_collisions(self) -> list[tuple[str, str]]:
        """The exempt link pairs."""
        return self.collision_model.allowed

    def min_distance(self, q: ArrayLike) -> float | NDArray[np.float64]:
        """Smallest signed distance (m) over checked pairs.

        A float for q (24,), an (N,) array for (N, 24).
        """
        return self.collision_model.min_distance(q)

    def self_collision(self, q: ArrayLike, margin: float = 0.0) -> list[tuple[str, str, float]]:
        """Pairs closer than ``margin`` (m) at ``q``: (link, link, distance), closest first."""
        return self.collision_model.contacts(q, margin)

    def make_safe(
        self,
        q: ArrayLike,
        margin: float | None = None,
        tolerance: float | None = None,
        max_iterations: int | None = None,
    ) -> tuple[NDArray[np.float64], Any]:
        """The nearest pose within limits that is free of self-collision.

        Pairs closer than ``margin`` (m) are pushed apart (a soft penalty,
        pulled back towards ``q``); a result is free when no pair penetrates
        deeper than ``tolerance`` (both 0.5 mm unless given; 100 iterations
        per round). Returns (q_safe, ok) for (24,), or
        ((N, 24), (N,) bools); when ok is False no safe pose was found and
        q_safe is the best attempt (within limits, possibly colliding): do
        not send it.
        """
        return self.collision_model.make_safe(q, margin, tolerance, max_iterations)
