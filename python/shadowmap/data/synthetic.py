"""Synthetic human hands in BigHand2.2M format: subjects x poses x viewpoints x sensor noise.

Frame ``i`` of a generator depends only on ``(seed, i)``, so chunks can be
made in any order, on any worker, and match. ``motion="frames"`` draws every
frame's subject, pose and view independently; ``motion="sequences"`` makes
each block of ``_BLOCK`` frames one continuous 30 Hz clip of one subject, as
BigHand was recorded. Each subject's hand is rendered
from one camera at its URDF root: the floating base puts the hand in front
of it, so a whole chunk is one batched renderer call per subject.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..vision import (
    BIGHAND_INTRINSICS,
    DEFAULT_CROP,
    CropSpec,
    Intrinsics,
    crop_depth,
    crop_window,
    keypoint_center,
    locate_hand,
)
from .bighand import BigHandWriter
from .human_hand import HandParams, HumanHand, base_from_pose
from .noise import DepthNoise, composite, plane_depth
from .poses import library, min_jerk, pose_sequence, random_poses

_STRUCTURED_LIGHT = DepthNoise.structured_light()
_BLOCK = 256  # frames drawn together; part of the seed -> frame mapping
MOTIONS = ("frames", "sequences")
CLIP_FRAMES = _BLOCK  # frames per clip with motion="sequences"
CLIP_RATE_HZ = 30.0  # BigHand's frame rate: a block is an 8.5 s clip
CLIP_TURN_DEG = (20.0, 60.0)  # how far the forearm turns over a clip
CLIP_DRIFT = 0.3  # how far the hand centre drifts over a clip, per axis, as a fraction of its range


@dataclass(frozen=True)
class Viewpoints:
    """Where hands appear, like BigHand: 300-800 mm away, any palm orientation, off-centre.

    ``depth_mm``: range of the hand centre's depth; ``spread``: fraction of
    the image (about its centre) the hand centre may land in;
    ``max_toward_camera``: the forearm may point at most this much (cosine)
    toward the camera (the subject stands behind their hand).
    """

    depth_mm: tuple[float, float] = (300.0, 800.0)
    spread: float = 0.7
    max_toward_camera: float = 0.1

    def __post_init__(self) -> None:
        lo, hi = self.depth_mm
        if not (50.0 <= lo <= hi <= 3000.0 and 0.0 <= self.spread <= 1.0):
            raise ValueError(f"Viewpoints: bad depth range {self.depth_mm} or spread {self.spread}")
        if not -1.0 < self.max_toward_camera <= 1.0:
            raise ValueError("Viewpoints.max_toward_camera must be in (-1, 1]")


@dataclass
class SyntheticFrames:
    """A batch in BigHand form plus the generator's ground truth."""

    index: NDArray[np.int64]  # (N,) frame numbers
    subject: NDArray[np.int64]  # (N,)
    keypoints: NDArray[np.float64]  # (N, 21, 3) mm, camera frame
    depth: NDArray  # (N, 480, 640) uint16 mm, or (N, S, S) float32 mm crops
    pose: NDArray[np.float64]  # (N, 22) articulation (rad)
    q: NDArray[np.float64]  # (N, 28) full joint vectors of the subject's HumanHand
    center: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))  # (N, 3) uvz


def random_rotations(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """Uniform rotations (n, 3, 3) from normalised Gaussian quaternions."""
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    ).transpose(2, 0, 1)


class SyntheticHands:
    """A deterministic stream of synthetic BigHand frames.

    ``subjects``: how many random adults (subject 0 is the average hand);
    ``noise``: a :class:`DepthNoise` or None for clean depth; ``clutter``:
    probability of a body plane behind the hand and a table below it (per
    clip with ``motion="sequences"``); ``motion``: ``"frames"`` (i.i.d.) or
    ``"sequences"`` (see the module docstring).
    """

    def __init__(
        self,
        seed: int = 0,
        subjects: int = 8,
        intrinsics: Intrinsics = BIGHAND_INTRINSICS,
        noise: DepthNoise | None = _STRUCTURED_LIGHT,
        clutter: float = 0.0,
        views: Viewpoints = Viewpoints(),
        motion: str = "frames",
    ) -> None:
        if motion not in MOTIONS:
            raise ValueError(f"motion must be one of {MOTIONS}, got {motion!r}")
        if subjects < 1:
            raise ValueError(f"subjects must be >= 1, got {subjects}")
        if not 0.0 <= clutter <= 1.0:
            raise ValueError(f"clutter must be a probability, got {clutter}")
        self.seed = int(seed)
        self.intrinsics = intrinsics
        self.noise = noise
        self.clutter = clutter
        self.views = views
        self.motion = motion
        rng = np.random.default_rng([self.seed, 1 << 20])
        params = [HandParams()] + [HandParams.sample(rng) for _ in range(subjects - 1)]
        self.hands = [HumanHand(p) for p in params]
        self.libraries = [library(h) for h in self.hands]
        self._camera = None
        self._blocks: dict[int, tuple] = {}

    # -- sampling ---------------------------------------------------------------
    def _rng(self, i: int, stream: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, int(i), stream])

    def _block(self, b: int) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Subject, pose (22,), forearm rotation, centre target (u, v, z mm) of block b's frames.

        Drawn a block at a time (vectorised) and cached, so any chunking of the
        frame range gives the same frames.
        """
        if b in self._blocks:
            return self._blocks[b]
        blk = self._clip(b) if self.motion == "sequences" else self._independent(b)
        if len(self._blocks) >= 4:
            self._blocks.pop(next(iter(self._blocks)))
        self._blocks[b] = blk
        return blk

    def _bounds(self) -> tuple[NDArray, NDArray]:
        """Box (u, v, z mm) the keypoint centre lands in."""
        intr, v = self.intrinsics, self.views
        size = np.array([intr.width, intr.height])
        lo, hi = size / 2 - 0.5 * v.spread * size, size / 2 + 0.5 * v.spread * size
        return np.append(lo, v.depth_mm[0]), np.append(hi, v.depth_mm[1])

    def _independent(self, b: int) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        n, rng = _BLOCK, self._rng(b, 0)
        subject = rng.integers(len(self.hands), size=n)
        poses = np.empty((n, 22))
        for s in range(len(self.hands)):
            m = subject == s
            poses[m] = random_poses(self._rng(b, 10 + s), int(m.sum()), self.libraries[s])
        # Forearm z points from the elbow to the wrist: z[2] > 0 points it at the camera.
        rots = np.empty((0, 3, 3))
        while len(rots) < n:
            cand = random_rotations(rng, 2 * n)
            rots = np.concatenate([rots, cand[cand[:, 2, 2] <= self.views.max_toward_camera]])
        intr, v = self.intrinsics, self.views
        size = np.array([intr.width, intr.height])
        uv = size / 2 + rng.uniform(-0.5, 0.5, (n, 2)) * v.spread * size
        targets = np.column_stack([uv, rng.uniform(*v.depth_mm, n)])
        return subject, poses, rots[:n], targets

    def _clip(self, b: int) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Block ``b`` as one 30 Hz clip: one subject, keyframed articulation,
        the forearm turning and the hand drifting (both minimum-jerk over the clip)."""
        n, rng = _BLOCK, self._rng(b, 0)
        s = int(rng.integers(len(self.hands)))
        poses = pose_sequence(self._rng(b, 10), n / CLIP_RATE_HZ, CLIP_RATE_HZ, self.libraries[s])
        ramp = min_jerk(np.arange(n) / (n - 1))
        rots = self._turning(rng, ramp)
        lo, hi = self._bounds()
        start = rng.uniform(lo, hi)
        end = np.clip(start + rng.uniform(-1, 1, 3) * CLIP_DRIFT * (hi - lo), lo, hi)
        targets = start + ramp[:, None] * (end - start)  # inside the box: a convex blend
        return np.full(n, s, np.int64), poses[:n], rots, targets

    def _turning(self, rng: np.random.Generator, ramp: NDArray) -> NDArray[np.float64]:
        """Forearm rotations (n, 3, 3): a random start turned about a fixed axis
        by ``ramp`` times a random angle, every one within ``max_toward_camera``."""
        limit = self.views.max_toward_camera
        for _ in range(10_000):
            start = random_rotations(rng, 1)[0]
            axis = rng.standard_normal(3)
            angle = np.deg2rad(rng.uniform(*CLIP_TURN_DEG)) * ramp
            rots = _axis_angle(axis / np.linalg.norm(axis), angle) @ start
            if (rots[:, 2, 2] <= limit).all():
                return rots
        raise ValueError(f"Viewpoints.max_toward_camera {limit} leaves no room for a turning clip")

    def _place(self, s: int, poses: NDArray, rots: NDArray, targets: NDArray):
        """Joint vectors and keypoints (mm) putting each keypoint centre at its target."""
        hand = self.hands[s]
        q = hand.q(poses, base_from_pose(rots, np.zeros((len(poses), 3))))
        kp0 = hand.keypoints(q)
        shift = self.intrinsics.back_project(targets) - keypoint_center(kp0)
        q[:, hand._base[:3]] = shift / 1000.0
        return q, kp0 + shift[:, None, :]

    def _plan(self, indices: NDArray[np.int64]):
        n = len(indices)
        if n == 0 or indices[0] < 0:
            raise ValueError(
                f"frames: need count >= 1 and start >= 0, got {len(indices)} from {indices[:1]}"
            )
        subject = np.empty(n, np.int64)
        poses, rots, targets = np.empty((n, 22)), np.empty((n, 3, 3)), np.empty((n, 3))
        for b in np.unique(indices // _BLOCK):
            m = indices // _BLOCK == b
            blk = self._block(int(b))
            k = indices[m] % _BLOCK
            subject[m], poses[m], rots[m], targets[m] = (a[k] for a in blk)
        q = np.empty((n, self.hands[0].dof))
        kp = np.empty((n, 21, 3))
        for s in np.unique(subject):
            m = subject == s
            q[m], kp[m] = self._place(int(s), poses[m], rots[m], targets[m])
        return subject, poses, q, kp

    # -- rendering ----------------------------------------------------------------
    def camera(self):
        """The renderer camera at the hand's root (the BigHand sensor)."""
        if self._camera is None:
            from .. import _core

            if not hasattr(_core, "Camera"):
                raise RuntimeError("this build of shadowmap has no renderer (shadowmap.Camera)")
            self._camera = self.intrinsics.camera(near=0.05, far=3.0)
        return self._camera

    def _render(self, subject, q, centers_m=None, spec: CropSpec = DEFAULT_CROP):
        """Clean depth (N, H, W) float32 mm, one batched call per subject."""
        size = (
            (self.intrinsics.height, self.intrinsics.width)
            if centers_m is None
            else (spec.size,) * 2
        )
        out = np.empty((len(q),) + size, np.float32)
        cam = self.camera()
        for s in np.unique(subject):
            m = np.flatnonzero(subject == s)
            model = self.hands[int(s)].model
            if centers_m is None:
                d = model.render_depth(q[m], [cam])
            else:
                cube = spec.in_metres().cube[0]
                d = model.render_depth(q[m], [cam], crop=centers_m[m], cube=cube, size=spec.size)
            out[m] = np.asarray(d, np.float32).reshape((len(m),) + size)
        out *= np.float32(1000.0)  # m -> mm, in place
        return out

    def _clutter(self, i: int, depth: NDArray[np.float32], kp: NDArray) -> NDArray[np.float32]:
        # One scene per clip: a body and table that jump every frame are no sequence.
        rng = self._rng(i // _BLOCK if self.motion == "sequences" else i, 2)
        if rng.random() >= self.clutter:
            return depth
        # Body: a plane 100-450 mm behind the farthest keypoint, slightly turned
        # (the forearm may reach into it, as arms do).
        tilt = rng.normal(0, 0.15, 2)
        n_body = np.array([tilt[0], tilt[1], -1.0])
        off_body = float((kp @ n_body).min()) - rng.uniform(100, 450)
        body = plane_depth(self.intrinsics, n_body, off_body)
        # Table: below camera and hand (never between them), pitched +-0.5 rad.
        a = rng.uniform(-0.5, 0.5)
        n = np.array([0.0, -np.cos(a), np.sin(a)])  # "up" (-y), tilted
        offset = min(0.0, float((kp @ n).min()) - 40.0) - rng.uniform(60, 250)
        table = plane_depth(self.intrinsics, n, offset)
        return composite(depth, composite(table, body))

    def ground_truth(self, start: int, count: int) -> SyntheticFrames:
        """Frames ``start .. start+count-1`` without rendering (``depth`` is empty)."""
        idx = np.arange(start, start + count, dtype=np.int64)
        subject, poses, q, kp = self._plan(idx)
        center = self.intrinsics.project(keypoint_center(kp))
        return SyntheticFrames(idx, subject, kp, np.zeros((0,), np.uint16), poses, q, center)

    def frames(self, start: int, count: int) -> SyntheticFrames:
        """Frames ``start .. start+count-1``: BigHand keypoints and 640x480 uint16 depth (mm)."""
        idx = np.arange(start, start + count, dtype=np.int64)
        subject, poses, q, kp = self._plan(idx)
        clean = self._render(subject, q)
        depth = np.empty(clean.shape, np.uint16)
        for j, i in enumerate(idx):
            d = self._clutter(int(i), clean[j], kp[j]) if self.clutter else clean[j]
            if self.noise is not None:
                d = self.noise.apply(d, self._rng(int(i), 1), self.intrinsics.fx)
            depth[j] = np.rint(d)  # within 1..3000 mm (the far plane): fits uint16
        center = self.intrinsics.project(keypoint_center(kp))
        return SyntheticFrames(idx, subject, kp, depth, poses, q, center)

    def crops(
        self, start: int, count: int, spec: CropSpec = DEFAULT_CROP, center: str = "keypoints"
    ) -> SyntheticFrames:
        """The fast path: only the (size, size) crop around each hand, float32 mm (0 = none).

        ``center="keypoints"``: the crop :func:`shadowmap.vision.crop_from_keypoints`
        would cut from the full frame. ``center="depth"``: the crop around the
        centre :func:`shadowmap.vision.locate_hand` finds from depth alone,
        as the teleop loop crops (it has no keypoints); it is located in a
        window of three cubes, room for the sphere of one cube it looks in. Frames
        where no hand is found get an empty crop and a NaN centre.
        """
        if center not in ("keypoints", "depth"):
            raise ValueError(f"center must be 'keypoints' or 'depth', got {center!r}")
        idx = np.arange(start, start + count, dtype=np.int64)
        subject, poses, q, kp = self._plan(idx)
        centers = keypoint_center(kp)
        window = spec if center == "keypoints" else spec.scaled(3, 3 * spec.size)
        clean = self._render(subject, q, centers / 1000.0, window)
        if self.noise is not None:
            f = self.intrinsics.fx
            scale = window.size / (window.cube[0] * f / centers[:, 2])  # crop px per sensor px
            rngs = [self._rng(int(i), 1) for i in idx]
            clean = self.noise.apply(clean, rngs, f, scale)
        uvz = self.intrinsics.project(centers)
        self._outside_sensor(clean, uvz, window)
        if center == "depth":
            clean, uvz = self._relocate(clean, uvz, window, spec)
        return SyntheticFrames(idx, subject, kp, clean, poses, q, uvz)

    def _outside_sensor(self, crops, uvz, spec: CropSpec) -> None:
        """Blanks crop pixels beyond the sensor's image, as a crop of a real frame has none."""
        k = self.intrinsics
        x = np.arange(spec.size) + 0.5
        for j, c in enumerate(uvz):
            u0, v0, u1, v1 = crop_window(c, k, spec)
            u = x * (u1 - u0) / spec.size + u0  # crop pixel centre -> sensor pixel
            v = x * (v1 - v0) / spec.size + v0
            crops[j][:, (u < -0.5) | (u >= k.width - 0.5)] = 0
            crops[j][(v < -0.5) | (v >= k.height - 0.5), :] = 0

    def _relocate(self, wide, uvz, window: CropSpec, spec: CropSpec):
        """Crops of ``spec`` around the depth-located hand inside ``wide`` windows."""
        k = self.intrinsics
        out = np.zeros((len(wide), spec.size, spec.size), np.float32)
        located = np.full((len(wide), 3), np.nan)
        for j, (u, v, z) in enumerate(uvz):
            # The window is a camera of its own: same centre of projection, scaled pixels.
            u0, v0, _, _ = crop_window((u, v, z), k, window)
            sx = window.size / (window.cube[0] * k.fx / z)
            sy = window.size / (window.cube[1] * k.fy / z)
            wk = Intrinsics(k.fx * sx, k.fy * sy, sx * (k.cx - u0) - 0.5, sy * (k.cy - v0) - 0.5,
                            window.size, window.size)  # fmt: skip
            box = (-sx * u0, -sy * v0, sx * (k.width - u0), sy * (k.height - v0))
            c = locate_hand(wide[j], wk, spec, sensor=box)
            if c is None:
                continue
            out[j] = crop_depth(wide[j], c, wk, spec)[0]
            located[j] = ((c[0] + 0.5) / sx + u0, (c[1] + 0.5) / sy + v0, c[2])
        return out, located

    def sequence(
        self, duration_s: float, rate_hz: float = 30.0, subject: int = 0, seed: int = 0
    ) -> SyntheticFrames:
        """A smooth clip for the teleop demo: pose keyframes blended at ``rate_hz``.

        The hand faces the camera, drifts and turns slowly (sinusoids of a few
        cm and ~15 degrees); each frame is rendered and noised as in :meth:`frames`.
        """
        if not 0 <= subject < len(self.hands):
            raise ValueError(f"subject must be in 0..{len(self.hands) - 1}, got {subject}")
        rng = np.random.default_rng([self.seed, seed, 3])
        art = pose_sequence(rng, duration_s, rate_hz, self.libraries[subject])
        n = len(art)
        t = np.arange(n) / rate_hz
        ph = rng.uniform(0, 2 * np.pi, 6)
        wob = np.deg2rad(15) * np.sin(
            2 * np.pi * np.array([0.11, 0.07, 0.05])[:, None] * t + ph[:3, None]
        )
        rots = np.stack([_facing_camera(*w) for w in wob.T])
        intr = self.intrinsics
        drift = np.sin(2 * np.pi * 0.09 * t[:, None] + ph[None, 3:])
        targets = np.column_stack(
            [
                intr.width / 2 + 60 * drift[:, 0],
                intr.height / 2 + 40 * drift[:, 1],
                float(np.mean(self.views.depth_mm)) + 80 * drift[:, 2],
            ]
        )
        q, kp = self._place(subject, art, rots, targets)
        sub = np.full(n, subject, np.int64)
        clean = self._render(sub, q)
        depth = np.empty(clean.shape, np.uint16)
        for j in range(n):
            d = clean[j]
            if self.noise is not None:
                d = self.noise.apply(d, np.random.default_rng([self.seed, seed, 4, j]), intr.fx)
            depth[j] = np.rint(d)  # within 1..3000 mm (the far plane): fits uint16
        center = intr.project(keypoint_center(kp))
        return SyntheticFrames(np.arange(n, dtype=np.int64), sub, kp, depth, art, q, center)

    def write(self, root: str | os.PathLike[str], count: int, layout: str = "subjects",
              chunk: int = 64) -> None:  # fmt: skip
        """Writes ``count`` frames as a BigHand folder (see :class:`BigHandWriter`)."""
        with BigHandWriter(root, layout, self.intrinsics) as w:
            for start in range(0, count, chunk):
                fr = self.frames(start, min(chunk, count - start))
                for k, d, s in zip(fr.keypoints, fr.depth, fr.subject, strict=True):
                    w.add(k, d, int(s))


def _axis_angle(axis: NDArray, angles: NDArray) -> NDArray[np.float64]:
    """Rotations (n, 3, 3) by ``angles`` (n,) about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.asarray(angles, np.float64)[:, None, None]
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def _facing_camera(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """Forearm rotation with the palm toward the camera, fingers up, turned by small angles."""
    base = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx @ base
