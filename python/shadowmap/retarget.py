"""Retargeting human hand keypoints to Shadow joint angles (TeachNet's
optimized mapping), with typed options and diagnostics.

Conventions: BigHand keypoints are (21, 3) in BigHand order, millimetres,
depth-camera frame (``BIGHAND_NAMES``); joint vectors are in ``JOINT_NAMES``
order; robot-frame goals for :meth:`Retargeter.solve` are metres.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core, spec
from .hand import ShadowHand, as_real

#: BigHand2.2M joint names, in file order (``spec.BIGHAND_JOINTS``).
BIGHAND_NAMES: tuple[str, ...] = spec.BIGHAND_JOINTS
_D: dict[str, Any] = _core.retarget_defaults()


@dataclass(frozen=True)
class RetargetOptions:
    """Options of the mapping and the solver (defaults come from the Rust core).

    Mapping:
        distal: ``"fixed"`` holds every J1 (thumb too) at ``distal_angle``
            (TeachNet's stiff fingertips); ``"coupled"`` ties FF/MF/RF/LF
            ``J1 = coupling_ratio * J2`` (one tendon; J1 <= J2 as ratio <= 1)
            and holds THJ1 at ``distal_angle`` (the default: what the real hand
            accepts; docs/mapping.md); ``"free"`` solves every J1.
        wrist: (WRJ2, WRJ1) held, rad.
        tip_weight, pip_weight, dip_weight, mcp_weight, direction_weight:
            weights multiplying squared goal errors: fingertip and PIP/DIP
            positions, the MCP position (only where it can move: the little
            finger's LFJ5), and the directions of the five proximal phalanges
            and the thumb distal phalanx. A direction error counts as a
            position error at the far end of its phalanx. 0 drops a goal.
        replace_lengths: keep human segment directions with robot lengths
            (measured on the model at the zero pose); False uses the human
            keypoints (m, wrist frame) as targets unchanged.
        anchor: ``"knuckle"`` starts each finger's target chain at the
            robot's knuckle (LF: the point of its LFJ5 circle the human
            wrist->MCP ray hits); ``"wrist"`` is the paper's
            wrist->MCP direction at the robot's length.
        palm_frame: ``"fit"`` turns the human hand by the rotation that best
            aligns its wrist and index, middle and ring MCPs (the points rigid
            with the palm) with the robot's wrist and knuckles (least
            squares); ``"paper"`` is TeachNet's frame from the wrist, middle
            and ring MCPs, which swings with millimetres of keypoint noise
            (docs/mapping.md).
        mirror: mirror camera x first (left hand in, right Shadow hand out).
    Solver:
        collision: separate self-colliding results (coupled re-solve with
            ``collision_weight * max(0, collision_margin - d)^2`` per pair).
        penetration_tolerance: a result counts as collision-free when no
            pair penetrates deeper than this (m).
        restarts: deterministic restarts per finger on cold starts (and when
            a warm result's RMS goal error exceeds ``restart_threshold`` m).
        max_iterations: Levenberg-Marquardt iterations per solve.
        smoothness: warm solves also cost ``smoothness * |q - q_previous|^2``
            (rad): of two nearly equal minima the old one is kept, so a
            stream does not flip between them. 0 turns it off.
    """

    distal: Literal["fixed", "coupled", "free"] = _D["distal"]
    distal_angle: float = _D["distal_angle"]
    coupling_ratio: float = _D["coupling_ratio"]
    wrist: tuple[float, float] = _D["wrist"]
    tip_weight: float = _D["tip_weight"]
    pip_weight: float = _D["pip_weight"]
    dip_weight: float = _D["dip_weight"]
    mcp_weight: float = _D["mcp_weight"]
    direction_weight: float = _D["direction_weight"]
    anchor: Literal["knuckle", "wrist"] = _D["anchor"]
    palm_frame: Literal["fit", "paper"] = _D["palm_frame"]
    replace_lengths: bool = _D["replace_lengths"]
    mirror: bool = _D["mirror"]
    collision: bool = _D["collision"]
    collision_margin: float = _D["collision_margin"]
    collision_weight: float = _D["collision_weight"]
    penetration_tolerance: float = _D["penetration_tolerance"]
    restarts: int = _D["restarts"]
    max_iterations: int = _D["max_iterations"]
    restart_threshold: float = _D["restart_threshold"]
    smoothness: float = _D["smoothness"]

    def joint_roles(self) -> tuple[list[str], dict[str, float]]:
        """Independent joints this mapping solves (canonical order), and those it holds fixed.

        The wrist is always held; ``distal="fixed"`` also holds every J1 (the
        paper's 17 active joints). ``"coupled"`` holds THJ1; the other J1s
        follow their J2 (:meth:`tied_joints`), so it has the same 17.
        """
        fixed = spec.fixed_joints(self.distal, self.distal_angle, self.wrist)
        return spec.active_joints(self.distal), fixed

    def tied_joints(self) -> dict[str, tuple[str, float]]:
        """Joints that follow another: ``{joint: (source, ratio)}``, q[joint] = ratio * q[src]."""
        return spec.tied_joints(self.distal, self.coupling_ratio)

    @classmethod
    def of(cls, options: RetargetOptions | None = None, **overrides: Any) -> RetargetOptions:
        """``options`` (or the defaults) with ``overrides``; unknown names raise."""
        unknown = set(overrides) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise TypeError(f"unknown retargeting option(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(options or cls(), **overrides)


@dataclass(frozen=True)
class RetargetDiagnostics:
    """Per-frame diagnostics (arrays have the batch's leading shape).

    residuals: (..., goals) position error (m) or direction error (rad) per
    goal, named by ``goal_names``; cost: the weighted objective; iterations:
    LM iterations; converged: every solve reached a stationary point;
    min_distance: smallest signed link distance (m); collision_free: no
    penetration deeper than ``penetration_tolerance``.
    """

    goal_names: tuple[str, ...]
    residuals: NDArray[np.float64]
    cost: NDArray[np.float64]
    iterations: NDArray[np.int64]
    converged: NDArray[np.bool_]
    min_distance: NDArray[np.float64]
    collision_free: NDArray[np.bool_]

    @classmethod
    def _of(cls, d: dict[str, Any]) -> RetargetDiagnostics:
        # Every frame of a stream makes one: filled in directly rather than
        # through the frozen dataclass's __init__ (a quarter of a warm
        # retarget's time went there).
        out = object.__new__(cls)
        out.__dict__.update(d)
        if not isinstance(out.goal_names, tuple):
            out.__dict__["goal_names"] = tuple(out.goal_names)
        return out


Target = ArrayLike | Mapping[str, Any]
#: A goal for :meth:`Retargeter.goals`: a link name (its position), or
#: ``(link, "position" | "direction"[, weight])``.
GoalItem = str | tuple[str, str] | tuple[str, str, float]
GoalSet = _core.GoalSet


class Retargeter:
    """A stateful solver for a stream: each call warm-starts from the last.

    ``Retargeter(hand=None, options=None, **overrides)``: ``hand`` defaults to
    the bundled Shadow hand; ``overrides`` are :class:`RetargetOptions` fields.
    One stream is one thread's: a call while another thread is in one raises
    RuntimeError (give each thread its own Retargeter).
    """

    def __init__(
        self,
        hand: ShadowHand | None = None,
        options: RetargetOptions | None = None,
        **overrides: Any,
    ) -> None:
        self.hand = hand if hand is not None else ShadowHand()
        self.options = RetargetOptions.of(options, **overrides)
        self._core = _core.Retargeter(
            self.hand, self.hand.collision_model, dataclasses.asdict(self.options)
        )
        self._goal_cache: tuple[tuple, GoalSet] | None = None

    @classmethod
    def _wrap(
        cls, hand: ShadowHand, options: RetargetOptions, core: _core.Retargeter
    ) -> Retargeter:
        r = cls.__new__(cls)
        r.hand, r.options, r._core = hand, options, core
        r._goal_cache = None
        return r

    @property
    def goal_names(self) -> tuple[str, ...]:
        """Names of the goals of :meth:`retarget`, in residual order."""
        return tuple(self._core.goal_names)

    @property
    def previous(self) -> NDArray[np.float64] | None:
        """The warm start: the last solution, or None."""
        return self._core.previous

    @previous.setter
    def previous(self, q: ArrayLike | None) -> None:
        self._core.previous = q

    def reset(self) -> None:
        """Forget the warm start: the next call is a cold start with restarts."""
        self._core.reset()

    @overload
    def retarget(
        self, bighand_joints: ArrayLike, *, independent: bool = ...
    ) -> NDArray[np.float64]: ...
    @overload
    def retarget(
        self,
        bighand_joints: ArrayLike,
        return_diagnostics: Literal[True],
        *,
        independent: bool = ...,
    ) -> tuple[NDArray[np.float64], RetargetDiagnostics]: ...
    def retarget(
        self,
        bighand_joints: ArrayLike,
        return_diagnostics: bool = False,
        *,
        independent: bool = False,
    ) -> Any:
        """BigHand keypoints (21, 3) or (N, 21, 3), mm, camera frame -> (24,) or (N, 24).

        A batch runs in parallel in fixed chunks of 256 frames, each
        warm-started along the sequence (the first from the stream's warm
        start), so results do not depend on the number of threads.
        ``independent=True`` solves every frame cold and alone (restarts, no
        warm start, the stream's warm start untouched): each result depends
        on its own keypoints only, as dataset labels must.
        """
        out = self._core.retarget(bighand_joints, return_diagnostics, independent)
        if return_diagnostics:
            q, d = out
            return q, RetargetDiagnostics._of(d)
        return out

    def palm_keypoints(self, bighand_joints: ArrayLike) -> NDArray[np.float64]:
        """BigHand keypoints (21, 3) or (N, 21, 3), mm, camera frame, in this
        mapping's human palm frame (``palm_frame`` option): mm, wrist at the
        origin, fingers along +z, palm facing -y as on the robot."""
        return self._core.palm_keypoints(bighand_joints)

    def goals(self, goals: Iterable[GoalItem]) -> GoalSet:
        """Robot-frame goals compiled once, for :meth:`solve` with one (n, 3)
        array of targets per frame (no per-call packing or re-validation).

        Each item is a link name (its position, weight 1) or a tuple
        ``(link, "position" | "direction")`` or ``(link, kind, weight)``; a
        direction goal is on the link's z axis (default weight
        ``options.direction_weight``).
        """
        links: list[str] = []
        directions: list[bool] = []
        weights: list[float] = []
        for item in goals:
            link, kind, weight = (
                (item, "position", None) if isinstance(item, str) else (*item, None)[:3]
            )
            if kind not in ("position", "direction"):
                raise ValueError(
                    f"goal {link!r}: kind must be 'position' or 'direction', got {kind!r}"
                )
            if weight is None:
                weight = self.options.direction_weight if kind == "direction" else 1.0
            links.append(link)
            directions.append(kind == "direction")
            weights.append(float(as_real(weight, f"goal {link!r} weight")))
        return self._core.goals(links, directions, weights)

    @overload
    def solve(
        self,
        targets: GoalSet,
        points: ArrayLike,
        frame: Literal["palm", "root"] = ...,
        return_diagnostics: bool = ...,
    ) -> Any: ...
    @overload
    def solve(
        self,
        targets: Mapping[str, Target],
        frame: Literal["palm", "root"] = ...,
        return_diagnostics: bool = ...,
    ) -> Any: ...
    def solve(self, targets: Any, *args: Any, **kwargs: Any) -> Any:
        """Robot-frame goals -> (24,) joint angles (and diagnostics if asked).

        ``solve(goal_set, points, frame="palm", return_diagnostics=False)``:
        a goal set from :meth:`goals` and its targets, (n, 3) metres (points)
        or directions, in ``frame`` (the palm, or the model root). The fast
        form for a stream.

        ``solve(targets, frame="palm", return_diagnostics=False)``: ``targets``
        maps link names to a position (3,) (weight 1), or to a dict with any
        of ``position`` (3,), ``weight`` (of the position, default 1),
        ``direction`` (3,) for the link's z axis and ``direction_weight``
        (default ``options.direction_weight``).
        """
        if isinstance(targets, _core.GoalSet):
            return self._finish(self._core.solve(targets, *args, **kwargs), args, kwargs, 2)
        return self._solve_dict(targets, *args, **kwargs)

    def _finish(self, out: Any, args: tuple, kwargs: dict, at: int) -> Any:
        """Wraps the diagnostics dict of a core call (``return_diagnostics``
        the ``at``-th positional argument or a keyword)."""
        rd = args[at] if len(args) > at else kwargs.get("return_diagnostics", False)
        if rd:
            q, d = out
            return q, RetargetDiagnostics._of(d)
        return out

    def _solve_dict(
        self,
        targets: Mapping[str, Target],
        frame: Literal["palm", "root"] = "palm",
        return_diagnostics: bool = False,
    ) -> Any:
        items: list[GoalItem] = []
        points: list[NDArray[np.float64]] = []

        def add(link: str, kind: str, value: Any, weight: Any) -> None:
            v = as_real(value, f"targets[{link!r}] {kind}")
            if v.shape != (3,):
                raise ValueError(f"targets[{link!r}]: {kind} must have shape (3,), got {v.shape}")
            items.append((link, kind, float(as_real(weight, f"targets[{link!r}] weight"))))
            points.append(v)

        for link, t in targets.items():
            if isinstance(t, Mapping):
                extra = set(t) - {"position", "direction", "weight", "direction_weight"}
                if extra or not ({"position", "direction"} & set(t)):
                    raise ValueError(
                        f"targets[{link!r}]: expected keys position/direction/weight/"
                        f"direction_weight, got {sorted(t)}"
                    )
                if "position" in t:
                    add(link, "position", t["position"], t.get("weight", 1.0))
                if "direction" in t:
                    add(
                        link,
                        "direction",
                        t["direction"],
                        t.get("direction_weight", self.options.direction_weight),
                    )
            else:
                add(link, "position", t, 1.0)
        if not items:
            raise ValueError("targets: expected at least one goal")
        key = tuple(items)
        cached = self._goal_cache
        if cached is None or cached[0] != key:
            cached = self._goal_cache = (key, self.goals(items))
        out = self._core.solve(cached[1], np.array(points), frame, return_diagnostics)
        if return_diagnostics:
            q, d = out
            return q, RetargetDiagnostics._of(d)
        return out

    def make_safe(self, q: ArrayLike) -> tuple[NDArray[np.float64], Any]:
        """:meth:`ShadowHand.make_safe` with this retargeter's collision
        options (``collision_margin``, ``penetration_tolerance``,
        ``max_iterations``)."""
        o = self.options
        return self.hand.make_safe(q, o.collision_margin, o.penetration_tolerance, o.max_iterations)

    def robot_keypoints(self, q: ArrayLike) -> NDArray[np.float64]:
        """The robot's own keypoints in BigHand order, mm, palm frame: (..., 21, 3)."""
        return self._core.robot_keypoints(q)


@lru_cache(maxsize=8)
def _shared(options: RetargetOptions) -> Retargeter:
    return Retargeter(options=options)


def retarget(
    bighand_joints: ArrayLike,
    *,
    previous: ArrayLike | None = None,
    return_diagnostics: bool = False,
    **options: Any,
) -> Any:
    """BigHand keypoints (21, 3) or (N, 21, 3), mm, camera frame -> joint
    angles (24,) or (N, 24) on the bundled Shadow hand.

    ``previous`` (24,) warm-starts the solve (else a cold start with
    restarts); ``options`` are :class:`RetargetOptions` fields. Stateless:
    use :class:`Retargeter` for a stream.
    """
    shared = _shared(RetargetOptions.of(None, **options))
    r = Retargeter._wrap(shared.hand, shared.options, shared._core.fresh())
    if previous is not None:
        r.previous = previous
    return r.retarget(bighand_joints, return_diagnostics)  # type: ignore[call-overload]
