"""Recording and replay of teleop sessions (inputs and commands).

A session folder (format 2, documented in docs/teleop.md) holds
``meta.json``, ``commands.jsonl`` (one line per command: the command, the raw
network output, per-stage times) and ``arrays.zarr``, a zarr v3 group any
zarr reader opens: ``crops`` (M, S, S) float16, the network inputs, and, when
asked, ``frames`` (K, H, W) uint16, the raw depth frames in mm, both
Blosc/zstd compressed. Arrays are written in whole chunks by a background
thread, so the loop never waits on compression; a killed session stays
readable up to its last written chunk (and its last complete command line).
Sessions of format 1 (raw ``crops.f16`` / ``frames.u16``) still load.
"""

from __future__ import annotations

import json
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr
from numpy.typing import NDArray

from shadowmap.vision import Intrinsics

from .command import Command
from .sources import ArraySource

META, COMMANDS, ARRAYS = "meta.json", "commands.jsonl", "arrays.zarr"
CROPS, FRAMES = "crops.f16", "frames.u16"  # format 1's raw files, read only
FORMAT = 2


def _compressor():
    return zarr.codecs.BloscCodec(cname="zstd", clevel=3, shuffle="bitshuffle")


class _Appender:
    """Appends equal-shape items to a growing zarr array, a whole chunk at a time."""

    def __init__(self, group, name: str, shape: tuple[int, ...], dtype, chunk: int, pool) -> None:
        self.array = group.create_array(
            name,
            shape=(0, *shape),
            chunks=(chunk, *shape),
            dtype=dtype,
            compressors=_compressor(),
            fill_value=0,
        )
        self.chunk, self.pool, self.buf, self.n = chunk, pool, [], 0
        self.pending: Future | None = None

    def append(self, item: NDArray) -> int:
        self.buf.append(np.array(item, dtype=self.array.dtype, copy=True))
        self.n += 1
        if len(self.buf) == self.chunk:
            self.flush()
        return self.n - 1

    def flush(self) -> None:
        if not self.buf:
            return
        block, self.buf = np.stack(self.buf), []
        if self.pending is not None:
            self.pending.result()  # one write in flight: order kept, errors surface
        self.pending = self.pool.submit(self._write, block, self.n - len(block))

    def _write(self, block: NDArray, start: int) -> None:
        self.array.resize((start + len(block), *self.array.shape[1:]))
        self.array[start : start + len(block)] = block

    def close(self) -> None:
        self.flush()
        if self.pending is not None:
            self.pending.result()


class Recorder:
    def __init__(
        self,
        out: str | Path,
        meta: dict,
        crop_size: int,
        frame_shape: tuple[int, int] | None = None,
        chunk: int = 16,
    ) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.crop_size, self.frame_shape = int(crop_size), frame_shape
        meta = dict(
            meta,
            format=FORMAT,
            crop_size=self.crop_size,
            frame_shape=list(frame_shape) if frame_shape else None,
        )
        (self.out / META).write_text(json.dumps(meta, indent=2) + "\n")
        self._cmd = open(self.out / COMMANDS, "w")
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="recorder")
        group = zarr.open_group(self.out / ARRAYS, mode="w", zarr_format=3)
        group.attrs.update(
            schema="shadowmap.teleop.session", version=FORMAT, units={"frames": "mm"}
        )
        s = self.crop_size
        self._crops = _Appender(group, "crops", (s, s), np.float16, 4 * chunk, self._pool)
        self._frames = (
            _Appender(group, "frames", tuple(frame_shape), np.uint16, chunk, self._pool)
            if frame_shape
            else None
        )

    @property
    def n_crops(self) -> int:
        return self._crops.n

    @property
    def n_frames(self) -> int:
        return 0 if self._frames is None else self._frames.n

    def frame(self, depth: NDArray) -> int:
        """Stores a depth frame of the session's shape; its index, or -1 when not stored."""
        if self._frames is None or depth.shape != self.frame_shape or depth.dtype.kind not in "uif":
            return -1
        d = depth if depth.dtype == np.uint16 else np.clip(np.nan_to_num(depth), 0, 65535)
        return self._frames.append(d)

    def command(
        self, cmd: Command, raw: NDArray | None, times: dict[str, float], frame_rec: int = -1
    ) -> None:
        crop_rec = -1
        if cmd.crop is not None and cmd.crop.shape == (self.crop_size, self.crop_size):
            crop_rec = self._crops.append(cmd.crop)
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
        try:
            for a in (self._crops, self._frames):
                if a is not None:
                    a.close()
        finally:
            self._pool.shutdown()
            self._cmd.close()


class ArrayView:
    """A recorded zarr array, read lazily: ``len``, ``shape``, ``dtype``, indexing, ``np.asarray``.

    ``.zarr`` is the array itself.
    """

    def __init__(self, array) -> None:
        self.zarr = array

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.zarr.shape)

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(self.zarr.dtype)

    @property
    def ndim(self) -> int:
        return len(self.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key) -> NDArray:
        return np.asarray(self.zarr[key])

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __array__(self, dtype=None, copy=None) -> NDArray:
        a = np.asarray(self.zarr[...])
        return a if dtype is None else a.astype(dtype, copy=False)


@dataclass
class Session:
    path: Path
    meta: dict
    records: list[dict]
    crops: NDArray[np.float16] | ArrayView  # (M, S, S): a zarr array or (format 1) a memmap
    frames: NDArray[np.uint16] | ArrayView | None  # (K, H, W), likewise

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
            np.asarray(self.frames[:]),
            Intrinsics(**self.meta["intrinsics"]),
            fps,
            name=f"replay:{self.path}",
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
    if (path / ARRAYS).is_dir():
        group = zarr.open_group(path / ARRAYS, mode="r")
        crops = ArrayView(group["crops"])
        frames = ArrayView(group["frames"]) if "frames" in group else None
        if frames is not None and len(frames) == 0:
            frames = None
        return Session(path, meta, records, crops, frames)
    n = (path / CROPS).stat().st_size // (2 * s * s)  # format 1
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
