"""Recording and replay of teleop sessions (inputs and commands).

A session folder holds ``meta.json``, ``commands.jsonl`` (one line per command:
the command, the raw network output, per-stage times), ``crops.f16`` (the
network inputs, raw float16) and, when asked, ``frames.u16`` (the raw depth
frames, uint16 mm). Raw appends keep recording cheap and a killed session
readable up to its last complete record.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from shadowmap.data.camera import Intrinsics

from .sinks import Command
from .sources import ArraySource

META, COMMANDS, CROPS, FRAMES = "meta.json", "commands.jsonl", "crops.f16", "frames.u16"


class Recorder:
    def __init__(
        self,
        out: str | Path,
        meta: dict,
        crop_size: int,
        frame_shape: tuple[int, int] | None = None,
    ) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.crop_size, self.frame_shape = int(crop_size), frame_shape
        meta = dict(
            meta, crop_size=self.crop_size, frame_shape=list(frame_shape) if frame_shape else None
        )
        (self.out / META).write_text(json.dumps(meta, indent=2) + "\n")
        self._cmd = open(self.out / COMMANDS, "w")
        self._crops = open(self.out / CROPS, "wb")
        self._frames = open(self.out / FRAMES, "wb") if frame_shape else None
        self.n_crops = self.n_frames = 0

    def frame(self, depth: NDArray) -> int:
        """Stores a depth frame of the session's shape; its index, or -1 when not stored."""
        if self._frames is None or depth.shape != self.frame_shape or depth.dtype.kind not in "uif":
            return -1
        d = (
            depth
            if depth.dtype == np.uint16
            else np.clip(np.nan_to_num(depth), 0, 65535).astype(np.uint16)
        )
        self._frames.write(np.ascontiguousarray(d).tobytes())
        self.n_frames += 1
        return self.n_frames - 1

    def command(
        self, cmd: Command, raw: NDArray | None, times: dict[str, float], frame_rec: int = -1
    ) -> None:
        crop_rec = -1
        if cmd.crop is not None and cmd.crop.shape == (self.crop_size, self.crop_size):
            self._crops.write(cmd.crop.astype(np.float16).tobytes())
            crop_rec, self.n_crops = self.n_crops, self.n_crops + 1
        rec = cmd.to_dict()
        rec.pop("name")
        rec.update(
            t=cmd.t,
            t_capture=None if np.isnan(cmd.t_capture) else cmd.t_capture,
            raw=None
            if raw is None
            else [float(x) if np.isfinite(x) else repr(float(x)) for x in np.ravel(raw)],
            crop_index=crop_rec,
            frame_index=frame_rec,
            times={k: round(v, 7) for k, v in times.items()},
        )
        self._cmd.write(json.dumps(rec) + "\n")

    def close(self) -> None:
        for f in (self._cmd, self._crops, self._frames):
            if f is not None:
                f.close()


@dataclass
class Session:
    path: Path
    meta: dict
    records: list[dict]
    crops: NDArray[np.float16]  # (M, S, S)
    frames: NDArray[np.uint16] | None  # (K, H, W)

    @property
    def q(self) -> NDArray[np.float64]:
        return np.array([r["position"] for r in self.records], dtype=np.float64)

    @property
    def t(self) -> NDArray[np.float64]:
        return np.array([r["t"] for r in self.records], dtype=np.float64)

    def raw(self, i: int) -> NDArray[np.float64] | None:
        r = self.records[i]["raw"]
        return (
            None if r is None else np.array([float(x) for x in r], dtype=np.float64)
        )  # 'nan'/'inf' stored as text

    def source(self, fps: float | None = None) -> ArraySource:
        """The recorded frames as a source, to run a session again through another model."""
        if self.frames is None or len(self.frames) == 0:
            raise ValueError(
                f"{self.path}: the session was recorded without frames (use --record-frames)"
            )
        return ArraySource(
            self.frames, Intrinsics(**self.meta["intrinsics"]), fps, name=f"replay:{self.path}"
        )


def load_session(path: str | Path) -> Session:
    path = Path(path)
    if not (path / META).is_file():
        raise FileNotFoundError(f"{path} is not a recorded teleop session (no {META})")
    meta = json.loads((path / META).read_text())
    records = []
    with open(path / COMMANDS) as f:
        for line in f:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                break  # a truncated last line from a killed session
    s = int(meta["crop_size"])
    n = (path / CROPS).stat().st_size // (2 * s * s)
    crops = (
        np.memmap(path / CROPS, np.float16, "r", shape=(n, s, s))
        if n
        else np.zeros((0, s, s), np.float16)
    )
    frames = None
    if meta.get("frame_shape") and (path / FRAMES).is_file():
        h, w = meta["frame_shape"]
        k = (path / FRAMES).stat().st_size // (2 * h * w)
        frames = np.memmap(path / FRAMES, np.uint16, "r", shape=(k, h, w)) if k else None
    return Session(path, meta, records, crops, frames)
