"""The preview sink: the network's input crop beside the commanded Shadow hand.

The hand is drawn by shadowmap's depth renderer when the build has one
(``hand.render_depth`` and ``shadowmap.Camera``), else as a skeleton from
forward kinematics. Output: one PNG per frame, or a video browsers play:
H.264 in MP4 (``preview.mp4``) through PyAV's libx264, else OpenCV's H.264
encoder where its build has one, else VP9 in WebM (``preview.webm``) through
OpenCV. MPEG-4 Part 2 (``mp4v``), which browsers do not play, is never written.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from ..spec import FINGERS
from .command import Command, Sink

Renderer = Callable[[NDArray[np.float64]], NDArray[np.uint8]]  # q -> (S, S, 3) BGR


def depth_renderer(hand, size: int = 200) -> Renderer | None:
    """The commanded hand as depth from the frontal TeachNet view; None without a renderer."""
    try:
        from shadowmap.render import depth_preview, hand_center, teachnet_views
    except ImportError:
        return None
    if not hasattr(hand, "render_depth"):
        return None
    cam = teachnet_views()[0]
    centre = np.asarray(hand_center(hand, np.zeros(hand.dof)), dtype=np.float64).reshape(3)

    def render(q: NDArray[np.float64]) -> NDArray[np.uint8]:
        d = hand.render_depth(q, cam, crop=centre, cube=0.3, size=size)
        return depth_preview(np.asarray(d).reshape(size, size))

    return render


def skeleton_renderer(hand, size: int = 200) -> Renderer:
    """Keypoint chains from FK, looking at the palm (palm frame x right, z up)."""
    chains = [
        [f"{f}{k}" for k in ("knuckle", "proximal", "middle", "distal", "tip")] for f in FINGERS
    ]
    chains = [[link for link in c if link in hand.link_names] for c in chains]
    links = ["palm"] + [link for c in chains for link in c]
    scale = size / 0.26

    def px(p):
        return int(size / 2 - p[0] * scale), int(size * 0.95 - (p[2] + 0.03) * scale)

    def render(q: NDArray[np.float64]) -> NDArray[np.uint8]:
        pos = dict(zip(links, np.asarray(hand.link_positions(q, links, frame="palm")), strict=True))
        img = np.zeros((size, size, 3), np.uint8)
        for c in chains:
            pts = [px(pos["palm"])] + [px(pos[link]) for link in c]
            cv2.polylines(img, [np.array(pts, np.int32)], False, (200, 220, 90), 2)
            for p in pts[1:]:
                cv2.circle(img, p, 3, (60, 160, 255), -1)
        return img

    return render


class VideoWriter(abc.ABC):
    """Frames (BGR uint8, one size) into a browser-playable file; ``codec`` names it."""

    codec = ""
    path: Path

    @abc.abstractmethod
    def write(self, img: NDArray[np.uint8]) -> None: ...

    @abc.abstractmethod
    def close(self) -> None: ...


class PyAvH264(VideoWriter):
    """H.264 (yuv420p, ``+faststart``) in MP4 via PyAV's libx264."""

    codec = "h264"

    def __init__(self, path: Path, fps: float, size: tuple[int, int]) -> None:
        import av

        self.path = path
        self.out = av.open(str(path), "w", options={"movflags": "+faststart"})
        rate = Fraction(fps).limit_denominator(1001)
        self.stream = self.out.add_stream("libx264", rate=rate)
        self.stream.width, self.stream.height = size
        self.stream.pix_fmt = "yuv420p"
        self.stream.options = {"crf": "23", "preset": "veryfast"}
        self._av = av

    def write(self, img: NDArray[np.uint8]) -> None:
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(img), format="bgr24")
        for packet in self.stream.encode(frame):
            self.out.mux(packet)

    def close(self) -> None:
        for packet in self.stream.encode():
            self.out.mux(packet)
        self.out.close()


class OpenCvVideo(VideoWriter):
    """OpenCV's writer with a browser-playable fourcc (``avc1`` H.264 or ``VP90`` VP9)."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int], fourcc: str) -> None:
        self.path, self.codec = path, {"avc1": "h264", "VP90": "vp9"}[fourcc]
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
        try:
            self.writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, size)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if not self.writer.isOpened():
            self.writer.release()
            path.unlink(missing_ok=True)
            raise OSError(f"opencv cannot encode {self.codec} into {path}")

    def write(self, img: NDArray[np.uint8]) -> None:
        self.writer.write(img)

    def close(self) -> None:
        self.writer.release()


def _has_pyav_h264() -> bool:
    try:
        import av

        av.codec.Codec("libx264", "w")
    except Exception:  # not installed, or a build without libx264
        return False
    return True


#: The video encoders :func:`open_video` tries, in order.
VIDEO_BACKENDS = ("pyav-h264", "opencv-h264", "opencv-vp9")


def open_video(
    out: Path, fps: float, size: tuple[int, int], backends: tuple[str, ...] = VIDEO_BACKENDS
) -> VideoWriter:
    """The first of ``backends`` that can write here: H.264 MP4, else VP9 WebM."""
    tried = []
    for b in backends:
        try:
            if b == "pyav-h264":
                if not _has_pyav_h264():
                    raise OSError("PyAV with libx264 is not installed (pip install av)")
                return PyAvH264(out / "preview.mp4", fps, size)
            if b == "opencv-h264":
                return OpenCvVideo(out / "preview.mp4", fps, size, "avc1")
            if b == "opencv-vp9":
                return OpenCvVideo(out / "preview.webm", fps, size, "VP90")
            raise ValueError(f"unknown video backend {b!r}; choose from {VIDEO_BACKENDS}")
        except OSError as e:
            tried.append(f"{b}: {e}")
    raise OSError("no browser-playable video encoder here (" + "; ".join(tried) + ")")


class PreviewSink(Sink):
    """Writes ``out/preview_%06d.png`` (mode ``png``) or a video (mode ``video``).

    The video is ``out/preview.mp4`` (H.264) or ``out/preview.webm`` (VP9), see
    :func:`open_video`; the encoder is chosen when the sink opens, and the
    sink's name says which file and codec it writes.
    """

    def __init__(
        self,
        out: str | Path,
        hand=None,
        mode: str = "png",
        size: int = 200,
        fps: float = 30.0,
        render: Renderer | None = None,
        backends: tuple[str, ...] = VIDEO_BACKENDS,
    ) -> None:
        if mode not in ("png", "video"):
            raise ValueError(f"preview mode must be png or video, got {mode!r}")
        self.out, self.mode, self.size, self.fps = Path(out), mode, int(size), float(fps)
        self.out.mkdir(parents=True, exist_ok=True)
        if render is None:
            if hand is None:
                raise ValueError("PreviewSink needs a hand model or a render function")
            render = depth_renderer(hand, self.size) or skeleton_renderer(hand, self.size)
        self.render = render
        self.writer: VideoWriter | None = None
        self.written = 0
        if mode == "png":
            self.name = f"preview:{self.out} (png)"
        else:  # opened now, so that the name is true and a missing encoder fails at start
            w, h = 2 * self.size, self.size + self.size % 2
            self.frame_size = (w, h)  # even sides, as yuv420p needs
            self.writer = open_video(self.out, self.fps, self.frame_size, backends)
            self.name = f"video:{self.writer.path} ({self.writer.codec})"

    def compose(self, cmd: Command) -> NDArray[np.uint8]:
        s = self.size
        left = np.zeros((s, s, 3), np.uint8)
        if cmd.crop is not None:
            g = ((1.0 - np.clip(cmd.crop, -1, 1)) * 127.5).astype(np.uint8)  # near = bright
            left = cv2.cvtColor(
                cv2.resize(g, (s, s), interpolation=cv2.INTER_NEAREST), cv2.COLOR_GRAY2BGR
            )
        right = np.ascontiguousarray(self.render(cmd.q))
        if right.shape != (s, s, 3):
            right = cv2.resize(right, (s, s))
        img = np.concatenate([left, right], axis=1)
        colour = (80, 220, 80) if cmd.status in ("ok", "clamped") else (60, 60, 255)
        cv2.putText(
            img, f"{cmd.seq} {cmd.status}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1
        )
        return img

    def send(self, cmd: Command) -> None:
        img = self.compose(cmd)
        if self.mode == "png":
            cv2.imwrite(str(self.out / f"preview_{cmd.seq:06d}.png"), img)
        else:
            w, h = self.frame_size
            if img.shape[:2] != (h, w):
                img = cv2.copyMakeBorder(
                    img, 0, h - img.shape[0], 0, w - img.shape[1], cv2.BORDER_CONSTANT
                )
            self.writer.write(img)
        self.written += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
