"""The real per-chunk work: human frames -> crops, retarget, FK, nine robot views.

``TeachNetPairs`` is the build's producer. It holds only its configuration
(it travels to workers) and builds the generator, reader, hand model,
retargeter and cameras on first use in each process.

Chunk ``k`` of a synthetic build draws frames from its own reserved range
``[k * STRIDE * C, (k + 1) * STRIDE * C)`` of the generator (frame ``i``
depends only on ``(seed, i)``), in batches sized from the chunk's own accept
rate, until it has ``C`` accepted pairs: every slot is filled and the result
depends on ``k`` alone. A BigHand chunk takes frames ``[k*C, (k+1)*C)``;
rejected frames leave empty slots (``valid`` false). With ``motion="sequences"``
the generator's frames are 256-frame 30 Hz clips, so a chunk's pairs are runs
of consecutive clip frames.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from shadowmap import _core
from shadowmap._core import __version__
from shadowmap.data.bighand import BigHandReader
from shadowmap.data.noise import DepthNoise
from shadowmap.data.synthetic import MOTIONS, SyntheticHands
from shadowmap.hand import ShadowHand
from shadowmap.render import camera_set, cameras_to_dict
from shadowmap.retarget import Retargeter
from shadowmap.spec import CROP, JOINT_NAMES, KEYPOINT_LINKS, KEYPOINT_NAMES, ROBOT_VIEWS
from shadowmap.vision import (
    BIGHAND_INTRINSICS,
    CropSpec,
    crop_depth,
    locate_hand,
    normalize_depth,
)

from .build import ChunkResult
from .schema import pair_fields
from .splits import default_protocol

#: Frames reserved per slot of a synthetic chunk (a chunk may reject 3 of 4).
STRIDE = 4
REJECTS = ("empty_human_crop", "not_collision_free", "out_of_limits", "empty_robot_view")


@dataclass(frozen=True)
class PipelineConfig:
    source: str  # "synthetic" or "bighand"
    n: int | None = None  # synthetic: pairs; bighand: first n frames (None: all)
    root: str | None = None  # bighand folder
    seed: int = 0
    subjects: int = 8  # synthetic hand shapes
    noise: str = "structured_light"  # synthetic sensor noise, or "none"
    cube_mm: float = CROP.cube_mm
    size: int = CROP.size
    min_hand_pixels: int = 100
    retarget: dict[str, Any] = field(default_factory=dict)
    motion: str = "frames"  # synthetic: i.i.d. "frames" or 30 Hz "sequences"
    split: str | None = None  # "subject" or "frame"; None: frame for sequences, else subject

    def __post_init__(self) -> None:
        from .splits import PROTOCOLS

        if self.source not in ("synthetic", "bighand"):
            raise ValueError(f"source must be 'synthetic' or 'bighand', got {self.source!r}")
        if self.motion not in MOTIONS or (self.source == "bighand" and self.motion != "frames"):
            raise ValueError(f"motion must be one of {MOTIONS} (synthetic only): {self.motion!r}")
        if self.split is not None and self.split not in PROTOCOLS:
            raise ValueError(f"split must be one of {PROTOCOLS}, got {self.split!r}")
        if self.source == "synthetic" and (self.n is None or self.n < 1):
            raise ValueError("a synthetic build needs n >= 1 pairs")
        if self.source == "bighand" and not self.root:
            raise ValueError("a BigHand build needs root (the dataset folder)")


class TeachNetPairs:
    """The dataset producer (see the module docstring)."""

    def __init__(self, config: PipelineConfig):
        self.config = config
        self._state: dict[str, Any] | None = None
        if config.source == "synthetic":
            self.n_slots = int(config.n)
        else:
            reader = self._get()["reader"]
            n = len(reader)
            self.n_slots = n if config.n is None else min(n, int(config.n))
            # In the spec, so a resume refuses inputs changed since (same frame count).
            self.inputs = reader.fingerprint(self.n_slots)
        self.fields = pair_fields(config.size, len(self._get()["cameras"]))

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_state": None}

    def _get(self) -> dict[str, Any]:
        if self._state is None:
            c = self.config
            state: dict[str, Any] = {
                "hand": ShadowHand(),
                "cameras": camera_set(ROBOT_VIEWS),
                "retargeter": Retargeter(**c.retarget),
                "crop": CropSpec((c.cube_mm,) * 3, c.size),
            }
            if c.source == "synthetic":
                noise = None if c.noise == "none" else getattr(DepthNoise, c.noise)()
                state["source"] = SyntheticHands(c.seed, c.subjects, noise=noise, motion=c.motion)
            else:
                state["reader"] = BigHandReader(c.root)
            state["crop_intrinsics"] = (
                state["source"].intrinsics if c.source == "synthetic" else BIGHAND_INTRINSICS
            )
            self._state = state
        return self._state

    def spec(self) -> dict[str, Any]:
        spec = asdict(self.config)
        # Written only away from their defaults, so stores built before them still resume.
        if spec["motion"] == "frames":
            del spec["motion"]
        if spec["split"] is None or spec["split"] == default_protocol({**spec, "split": None}):
            del spec["split"]
        spec = {
            **spec,
            "hand_sha256": hashlib.sha256(_core.SHADOW_HAND_URDF.encode()).hexdigest(),
            "version": __version__,
        }
        if self.config.source == "bighand":
            spec["inputs"] = self.inputs
        return spec

    def attrs(self) -> dict[str, Any]:
        s = self._get()
        options = s["retargeter"].options
        active, fixed = options.joint_roles()
        spec = self.spec()
        return {
            **spec,
            "motion": self.config.motion,
            "split": default_protocol(spec),  # asked for; the summary says what was done
            "crop": {"cube": [self.config.cube_mm] * 3, "size": self.config.size, "unit": "mm"},
            "cameras": cameras_to_dict(s["cameras"]),
            "retarget_options": {
                **asdict(options),
                "active_joints": active,
                "fixed_joints": fixed,
                "tied_joints": {k: list(v) for k, v in options.tied_joints().items()},
            },
            "joint_names": list(JOINT_NAMES),
            "keypoint_names": list(KEYPOINT_NAMES),
            "lower": s["hand"].lower.tolist(),
            "upper": s["hand"].upper.tolist(),
            "human_keypoint_order": "BigHand2.2M (docs/reference.md section 4), mm, camera frame",
            "robot_keypoint_frame": "palm, m",
        }

    # -- the work -----------------------------------------------------------------

    def produce(self, k: int, slots: range) -> ChunkResult:
        if self.config.source == "bighand":
            arrays, reason = self._pairs(*self._bighand(slots.start, len(slots)))
            return ChunkResult(arrays, _count(reason), len(slots))
        return self._fill(len(slots), STRIDE * slots.start, STRIDE * slots.stop)

    def _fill(self, need: int, start: int, stop: int) -> ChunkResult:
        """The first ``need`` accepted frames of ``start..stop`` (in order)."""
        state = self._get()
        parts, reasons, nxt, got = [], [], start, 0
        while got < need:
            tried = nxt - start
            rate = max(got / tried if tried else 1.0, 0.25)
            batch = min(stop - nxt, max(16, int(np.ceil((need - got) / rate * 1.1))))
            if batch <= 0:
                raise RuntimeError(
                    f"frames {start}..{stop}: more than {STRIDE - 1} in {STRIDE} rejected "
                    f"({_count(np.concatenate(reasons))}); check the retargeting options"
                )
            # Centred from depth alone, as the teleop loop will crop.
            f = state["source"].crops(nxt, batch, state["crop"], center="depth")
            arrays, reason = self._pairs(f.depth, f.center, f.keypoints, f.subject, f.index)
            parts.append(arrays)
            reasons.append(reason)
            got += len(arrays["valid"])
            nxt += batch
        arrays = {name: np.concatenate([p[name] for p in parts])[:need] for name in parts[0]}
        reason = np.concatenate(reasons)
        last = int(np.flatnonzero(reason < 0)[need - 1])  # frames after it are not used
        return ChunkResult(arrays, _count(reason[: last + 1]), last + 1)

    def _pairs(self, crop_mm, center_uvz, keypoints, subject, index):
        """Accepted pairs of one batch, and a reject code per frame (-1: kept)."""
        state, c = self._get(), self.config
        n = len(crop_mm)
        reason = np.full(n, -1, np.int8)
        found = np.isfinite(center_uvz).all(1)
        human = np.ones((n, c.size, c.size), np.float32)
        for j in np.flatnonzero(found):
            human[j] = normalize_depth(crop_mm[j], center_uvz[j, 2], c.cube_mm)
        few = (human < 1.0).sum((1, 2)) < c.min_hand_pixels
        reason[few | ~found] = REJECTS.index("empty_human_crop")
        ok = np.flatnonzero(reason < 0)
        kp = np.asarray(keypoints, np.float64)
        # Every label solved cold and alone: it depends on its own keypoints
        # only, not on the frames before it or on which worker built what.
        q, diag = state["retargeter"].retarget(kp[ok], return_diagnostics=True, independent=True)
        q = np.asarray(q, np.float64)
        bad = ~np.asarray(_diag(diag, "collision_free"), bool)
        reason[ok[bad]] = REJECTS.index("not_collision_free")
        hand = state["hand"]
        outside = (
            ~np.isfinite(q).all(1) | (q < hand.lower - 1e-9).any(1) | (q > hand.upper + 1e-9).any(1)
        )
        reason[ok[outside & ~bad]] = REJECTS.index("out_of_limits")
        keep = ~(bad | outside)
        q, ok = q[keep], ok[keep]
        robot = self._render(q)
        empty = ((robot < 1.0).sum((2, 3)) < c.min_hand_pixels // 4).any(1)
        reason[ok[empty]] = REJECTS.index("empty_robot_view")
        sel = ~empty
        q, ok, robot = q[sel], ok[sel], robot[sel]
        centers = state["crop_intrinsics"].back_project(np.asarray(center_uvz, np.float64)[ok])
        per_frame = {
            k: np.asarray(_diag(diag, k))[keep][sel]
            for k in ("iterations", "converged", "min_distance")
        }
        arrays = {
            "human": human[ok].astype(np.float16),
            "robot": robot.astype(np.float16),
            "joints": q.astype(np.float32),
            "human_keypoints": kp[ok].astype(np.float32),
            "human_center": centers.astype(np.float32),
            "robot_keypoints": hand.keypoints(q, frame="palm").astype(np.float32),
            "subject": np.asarray(subject)[ok].astype(np.int32),
            "source_index": np.asarray(index)[ok].astype(np.int64),
            "valid": np.ones(len(ok), bool),
            "residual": _per_frame(_diag(diag, "residuals"))[keep][sel].astype(np.float32),
            "iterations": per_frame["iterations"].astype(np.int32),
            "converged": per_frame["converged"].astype(bool),
            "min_distance": per_frame["min_distance"].astype(np.float32),
        }
        return arrays, reason

    def _render(self, q: np.ndarray) -> np.ndarray:
        """The nine robot views (m, V, S, S), normalised like the human crop.

        The crop cube is centred on the mean of the palm origin and the 20
        keypoints (the robot's counterpart of ``keypoint_center``).
        """
        state, c = self._get(), self.config
        cams, cube = state["cameras"], c.cube_mm / 1000.0
        if len(q) == 0:
            return np.zeros((0, len(cams), c.size, c.size), np.float32)
        hand = state["hand"]
        centers = hand.link_positions(q, ["palm", *KEYPOINT_LINKS], frame=None).mean(1)
        depth = np.asarray(hand.render_depth(q, cams, crop=centers, cube=cube, size=c.size))
        out = np.empty(depth.shape, np.float32)
        for v, cam in enumerate(cams):
            z = cam.project(centers)[:, 2]
            for j in range(len(q)):
                out[j, v] = normalize_depth(depth[j, v], float(z[j]), cube)
        return out

    def _bighand(self, start: int, count: int):
        reader, spec = self._get()["reader"], self._get()["crop"]
        crops, centers, kps, subjects = [], [], [], []
        for i in range(start, start + count):
            frame = reader[i]
            depth = frame.depth().astype(np.float32)
            # Centred from depth alone, as the teleop loop will crop.
            center = locate_hand(depth, frame.intrinsics, spec)
            if center is None:
                center, crop = np.full(3, np.nan), np.zeros((spec.size, spec.size), np.float32)
            else:
                crop = crop_depth(depth, center, frame.intrinsics, spec)[0]
            crops.append(crop)
            centers.append(center)
            kps.append(frame.keypoints)
            subjects.append(-1 if frame.subject is None else frame.subject)
        index = np.arange(start, start + count, dtype=np.int64)
        return np.stack(crops), np.stack(centers), np.stack(kps), np.asarray(subjects), index


def _count(reason: np.ndarray) -> dict[str, int]:
    return {name: int((reason == i).sum()) for i, name in enumerate(REJECTS)}


def _diag(diag: Any, name: str) -> Any:
    return diag[name] if isinstance(diag, dict) else getattr(diag, name)


def _per_frame(residuals: Any) -> np.ndarray:
    """One residual per frame: the largest goal residual if given per goal."""
    r = np.asarray(residuals, np.float64)
    return r if r.ndim == 1 else np.abs(r.reshape(len(r), -1)).max(1)
