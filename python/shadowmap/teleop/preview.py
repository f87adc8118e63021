"""The preview sink: the network's input crop beside the commanded Shadow hand.

The hand is drawn by shadowmap's depth renderer when the build has one
(``hand.render_depth`` and ``shadowmap.Camera``), else as a skeleton from
forward kinematics. Output: one PNG per frame or an MP4 via opencv.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from .sinks import Command, Sink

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
    import shadowmap

    chains = [
        [f"{f}{k}" for k in ("knuckle", "proximal", "middle", "distal", "tip")]
        for f in shadowmap.FINGERS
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


class PreviewSink(Sink):
    """Writes ``out/preview_%06d.png`` (mode ``png``) or ``out/preview.mp4`` (mode ``video``)."""

    def __init__(
        self,
        out: str | Path,
        hand=None,
        mode: str = "png",
        size: int = 200,
        fps: float = 30.0,
        render: Renderer | None = None,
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
        self.writer = None
        self.name = f"preview:{self.out}"
        self.written = 0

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
            if self.writer is None:
                path = str(self.out / "preview.mp4")
                self.writer = cv2.VideoWriter(
                    path, cv2.VideoWriter_fourcc(*"mp4v"), self.fps, img.shape[1::-1]
                )
                if not self.writer.isOpened():
                    raise OSError(f"opencv cannot write video to {path}")
            self.writer.write(img)
        self.written += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
