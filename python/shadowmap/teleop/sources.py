"""Depth frame sources behind one small interface.

A :class:`Source` yields :class:`Frame` objects (depth in millimetres, 0 = no
data) until it returns None at the end of the stream. Implement ``read`` (and
``close`` if it holds a device) to plug in any camera.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shadowmap.data.bighand import (
    BigHandFormatError,
    BigHandReader,
    find_annotation_files,
    is_annotation_file,
)
from shadowmap.data.synthetic import SyntheticHands
from shadowmap.retarget import retarget
from shadowmap.vision import BIGHAND_INTRINSICS, Intrinsics

from .specs import SpecError


@dataclass
class Frame:
    depth: NDArray  # (H, W) depth in mm, uint16 or float; 0 = no data
    index: int
    t: float = 0.0  # time.perf_counter() when captured (the loop stamps it if 0)
    keypoints: NDArray[np.float64] | None = None  # (21, 3) mm ground truth, when known
    joints: NDArray[np.float64] | None = None  # (24,) rad ground truth, when known
    error: str = ""  # why this frame is unusable (the loop holds and says so), e.g. a bad file


class Source(abc.ABC):
    """One camera or recording. ``read`` blocks until the next frame.

    ``live``: frames come at the camera's pace whether or not the loop keeps
    up, so the loop drops stale ones; otherwise every frame is processed.
    """

    name = "source"
    live = False
    intrinsics: Intrinsics = BIGHAND_INTRINSICS

    @abc.abstractmethod
    def read(self) -> Frame | None: ...

    def close(self) -> None:  # noqa: B027 (optional hook: most need no clean-up)
        pass

    def __enter__(self) -> Source:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Paced(Source):
    """Optionally paces frames at ``fps`` (replaying a recording in real time)."""

    def __init__(self, fps: float | None) -> None:
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps}")
        self.period = None if fps is None else 1.0 / fps
        self.live = fps is not None  # paced like a camera
        self._next = 0.0

    def _pace(self) -> None:
        if self.period is None:
            return
        now = time.perf_counter()
        if self._next > now:
            time.sleep(self._next - now)
            now = self._next
        self._next = now + self.period


class ArraySource(_Paced):
    """Frames from an in-memory (N, H, W) array (or memory map), optionally looping."""

    def __init__(
        self,
        frames: ArrayLike,
        intrinsics: Intrinsics = BIGHAND_INTRINSICS,
        fps: float | None = None,
        loop: bool = False,
        keypoints: ArrayLike | None = None,
        joints: ArrayLike | None = None,
        name: str = "array",
    ) -> None:
        super().__init__(fps)
        self.frames = frames if isinstance(frames, np.ndarray) else np.asarray(frames)
        if self.frames.ndim != 3 or len(self.frames) == 0:
            raise ValueError(
                f"{name}: expected a non-empty (N, H, W) depth array, got shape {self.frames.shape}"
            )
        self.keypoints = None if keypoints is None else np.asarray(keypoints, dtype=np.float64)
        self.joints = None if joints is None else np.asarray(joints, dtype=np.float64)
        self.intrinsics, self.loop, self.name = intrinsics, loop, name
        self.i = 0

    def __len__(self) -> int:
        return len(self.frames)

    def read(self) -> Frame | None:
        if self.i >= len(self.frames):
            if not self.loop:
                return None
            self.i = 0
        k = self.i
        self.i += 1
        self._pace()
        return Frame(
            np.asarray(self.frames[k]),
            k,
            time.perf_counter(),
            None if self.keypoints is None else self.keypoints[k],
            None if self.joints is None else self.joints[k],
        )


class PngFolderSource(_Paced):
    """A folder of 16-bit depth PNGs (BigHand layout: ``image_D%08d.png``), in name order."""

    def __init__(
        self,
        folder: str | Path,
        intrinsics: Intrinsics = BIGHAND_INTRINSICS,
        fps: float | None = None,
    ) -> None:
        super().__init__(fps)
        self.folder = Path(folder)
        self.files = sorted(self.folder.glob("*.png"))
        if not self.files:
            raise FileNotFoundError(f"no .png depth images in {self.folder}")
        self.intrinsics, self.name, self.i = intrinsics, f"file:{folder}", 0

    def __len__(self) -> int:
        return len(self.files)

    def read(self) -> Frame | None:
        import cv2

        if self.i >= len(self.files):
            return None
        path = self.files[self.i]
        self.i += 1
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        self._pace()
        if img is None:  # one bad file is one bad frame, not the end of the session
            return Frame(
                np.zeros((0, 0), np.uint16),
                self.i - 1,
                time.perf_counter(),
                error=f"{path.name}: not a readable image",
            )
        # wrong bit depth or size is the loop's to report per frame, not fatal here
        return Frame(img, self.i - 1, time.perf_counter())


class BigHandSource(_Paced):
    """A BigHand folder or annotation file (any layout :class:`BigHandReader` reads), in
    annotation order, each frame with its annotation keypoints as ground truth.

    A malformed line, a missing image or a PNG that is not 16-bit of the intrinsics'
    size is one frame with ``error`` set (file:line and why), not the end of the
    session. ``loop`` starts over at the end.
    """

    def __init__(
        self,
        source: str | Path,
        intrinsics: Intrinsics = BIGHAND_INTRINSICS,
        fps: float | None = None,
        loop: bool = False,
        files: list[Path] | None = None,
    ) -> None:
        super().__init__(fps)
        # ``files``: the annotation files under ``source`` if already found (one tree walk)
        self.reader = BigHandReader(files or source, intrinsics)
        self.intrinsics, self.loop, self.name = intrinsics, loop, f"file:{source}"
        self._it = self.reader.entries()
        self.i, self._played = 0, 0  # frames handed out; of them, this pass

    def __len__(self) -> int:
        return len(self.reader)  # non-blank annotation lines (builds the line index)

    def read(self) -> Frame | None:
        fr = next(self._it, None)
        if fr is None and self.loop and self._played:
            self._it, self._played = self.reader.entries(), 0
            fr = next(self._it, None)
        if fr is None:
            return None
        self.i += 1
        self._played += 1
        k = self.i - 1
        try:
            if isinstance(fr, BigHandFormatError):
                raise fr
            depth = fr.depth()
        except BigHandFormatError as e:
            self._pace()
            return Frame(np.zeros((0, 0), np.uint16), k, time.perf_counter(), error=str(e))
        self._pace()
        return Frame(depth, k, time.perf_counter(), fr.keypoints)


def _bighand_files(folder: Path) -> list[Path] | None:
    """The annotation files if a folder is a BigHand tree rather than a plain folder of
    PNGs (no PNGs of its own without a ``.txt`` beside them, and annotation files below
    it whose first lines read as annotation lines), else None."""
    top = {p.suffix.lower() for p in folder.iterdir() if p.is_file()}
    if ".png" in top and ".txt" not in top:
        return None  # a plain folder of depth images, as before: no tree walk
    try:
        files = find_annotation_files(folder)
    except FileNotFoundError:
        return None
    return files if any(is_annotation_file(p) for p in files[:8]) else None


def file_source(
    path: str | Path,
    intrinsics: Intrinsics = BIGHAND_INTRINSICS,
    fps: float | None = None,
    loop: bool = False,
) -> Source:
    """``file:PATH``: a folder of 16-bit PNGs, a BigHand folder or annotation file,
    an ``.npy`` (N, H, W) array or an ``.npz``.

    A folder holding annotation files (:func:`~shadowmap.data.bighand.find_annotation_files`:
    in the root, per subject or per sequence) and no PNGs of its own without them is
    played as BigHand (:class:`BigHandSource`: annotation order, keypoint truth);
    other folders play their PNGs in name order (:class:`PngFolderSource`). A
    ``.txt`` whose first line reads as an annotation line is one BigHand file.
    An ``.npz`` holds ``depth`` (N, H, W) and optionally ``keypoints`` (N, 21, 3)
    and ``joints`` (N, 24) ground truth (what :func:`save_frames` writes).
    """
    path = Path(path)
    if path.is_dir():
        files = _bighand_files(path)
        if files:
            return BigHandSource(path, intrinsics, fps, loop, files=files)
        return PngFolderSource(path, intrinsics, fps)
    if not path.is_file():
        raise FileNotFoundError(f"file source: {path} does not exist")
    if path.suffix.lower() == ".txt":
        if is_annotation_file(path):
            return BigHandSource(path, intrinsics, fps, loop)
        raise ValueError(
            f"file source: {path} is neither a BigHand annotation file (an image name and "
            "63 numbers a line) nor a folder of PNGs nor an .npy/.npz array file"
        )
    if path.suffix == ".npy":
        return ArraySource(np.load(path, mmap_mode="r"), intrinsics, fps, loop, name=f"file:{path}")
    if path.suffix == ".npz":
        z = np.load(path)
        if "depth" not in z.files:
            raise ValueError(f"{path}: an .npz source needs a 'depth' array (has {z.files})")
        kp, jt = (z[k] if k in z.files else None for k in ("keypoints", "joints"))
        return ArraySource(z["depth"], intrinsics, fps, loop, kp, jt, name=f"file:{path}")
    raise ValueError(f"file source: {path} is neither a folder of PNGs nor an .npy/.npz array file")


def save_frames(
    path: str | Path,
    depth: ArrayLike,
    keypoints: ArrayLike | None = None,
    joints: ArrayLike | None = None,
) -> Path:
    """Writes an ``.npz`` that :func:`file_source` reads back."""
    arrays = {"depth": np.asarray(depth)}
    if keypoints is not None:
        arrays["keypoints"] = np.asarray(keypoints)
    if joints is not None:
        arrays["joints"] = np.asarray(joints)
    path = Path(path)
    np.savez(path, **arrays)
    return path


class RealSenseSource(Source):
    """An Intel RealSense depth camera through pyrealsense2 (an optional extra)."""

    live = True

    def __init__(
        self, width: int = 640, height: int = 480, fps: int = 60, timeout_ms: int = 1000
    ) -> None:
        try:
            import pyrealsense2 as rs
        except ImportError as e:
            raise RuntimeError(
                "the realsense source needs pyrealsense2 (pip install 'shadowmap[realsense]') "
                "and a connected camera"
            ) from e
        self.rs, self.timeout_ms, self.name = rs, timeout_ms, "realsense"
        self.pipeline = rs.pipeline()
        cfg = rs.config()
        cfg.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        profile = self.pipeline.start(cfg)
        sensor = profile.get_device().first_depth_sensor()
        self.to_mm = sensor.get_depth_scale() * 1000.0  # device units to mm
        intr = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        self.intrinsics = Intrinsics(intr.fx, intr.fy, intr.ppx, intr.ppy, intr.width, intr.height)
        self.i = 0

    def read(self) -> Frame | None:
        frames = self.pipeline.wait_for_frames(self.timeout_ms)
        depth = np.asanyarray(frames.get_depth_frame().get_data())
        if abs(self.to_mm - 1.0) > 1e-6:
            depth = np.round(depth * self.to_mm).clip(0, 65535).astype(np.uint16)
        self.i += 1
        return Frame(depth, self.i - 1, time.perf_counter())

    def close(self) -> None:
        self.pipeline.stop()


class SyntheticSource(_Paced):
    """The embedded default: smooth gesture clips of synthetic human hands as noisy depth.

    Clip ``k`` is ``SyntheticHands(seed).sequence(clip_s, rate_hz, subject=k % subjects,
    seed=k)``; the next clip is rendered in the background while this one plays.
    Frames carry the keypoints and, when this build can retarget, the retargeted
    joints as ground truth. Paced at ``fps`` (default ``rate_hz``), like a camera.
    """

    live = True

    def __init__(
        self,
        seed: int = 0,
        clip_s: float = 10.0,
        rate_hz: float = 30.0,
        fps: float | None = None,
        clips: int | None = None,
        subjects: int = 4,
        truth: bool = True,
    ) -> None:
        from concurrent.futures import ThreadPoolExecutor

        super().__init__(rate_hz if fps is None else fps)
        self.gen = SyntheticHands(seed=seed, subjects=subjects)
        self.gen.camera()  # fails now, with its message, if this build cannot render
        self.intrinsics, self.name = self.gen.intrinsics, f"synthetic:{seed}"
        self.clip_s, self.rate_hz, self.clips, self.truth = clip_s, rate_hz, clips, truth
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="teleop-synthetic")
        self._k, self._j, self._n = 0, 0, 0
        self._cur = self._clip(0)
        self._ahead = self._pool.submit(self._clip, 1)

    def _clip(self, k: int):
        fr = self.gen.sequence(self.clip_s, self.rate_hz, subject=k % len(self.gen.hands), seed=k)
        joints = None
        if self.truth:
            joints = np.asarray(retarget(fr.keypoints), dtype=np.float64)
        return fr.depth, fr.keypoints, joints

    def read(self) -> Frame | None:
        depth, kp, joints = self._cur
        if self._j >= len(depth):
            self._k += 1
            if self.clips is not None and self._k >= self.clips:
                return None
            self._cur, self._j = self._ahead.result(), 0
            self._ahead = self._pool.submit(self._clip, self._k + 1)
            depth, kp, joints = self._cur
        j = self._j
        self._j += 1
        self._n += 1
        self._pace()
        gt = None if joints is None else joints[j]
        return Frame(depth[j], self._n - 1, time.perf_counter(), kp[j], gt)

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def synthetic_source(seed: int = 0, fps: float | None = None, clips: int | None = None) -> Source:
    return SyntheticSource(seed, fps=fps, clips=clips)


def open_source(
    spec: str,
    fps: float | None = None,
    intrinsics: Intrinsics = BIGHAND_INTRINSICS,
    loop: bool = False,
) -> Source:
    """``synthetic[:SEED]``, ``file:PATH`` or ``realsense``."""
    kind, _, arg = spec.partition(":")
    if kind == "synthetic":
        try:
            seed = int(arg or 0)
        except ValueError:
            raise SpecError(f"source {spec!r}: expected synthetic or synthetic:SEED") from None
        return synthetic_source(seed, fps)
    if kind == "file":
        if not arg:
            raise SpecError("source file: needs a path, e.g. file:recordings/depth.npy")
        return file_source(arg, intrinsics, fps, loop)
    if kind == "realsense":
        return RealSenseSource()
    raise SpecError(f"unknown source {spec!r}; choose synthetic[:SEED], file:PATH or realsense")
