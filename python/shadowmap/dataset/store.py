"""The on-disk dataset: a zarr v3 store plus the build's own bookkeeping.

Layout of a dataset directory ``DIR``::

    DIR/dataset.json          manifest: format, build spec, fields (ours)
    DIR/pairs.zarr/           zarr v3 group, one array per field (opens with zarr alone)
    DIR/build/chunk-NNNNNN.json  one marker per completed build chunk
    DIR/summary.json, *.png   written when the build completes

Axis 0 of every array is the pair slot. Build chunk ``k`` owns slots
``[k*C, (k+1)*C)`` and exactly one storage object per array (a plain chunk,
or a shard for image fields), so workers never share a file. Slots a chunk
did not fill (rejected BigHand frames) hold the fill value and ``valid`` is
false there.

Chunk files are encoded here, not through zarr-python: its per-chunk
overhead (about 1 ms per image) would dominate the build and random reads.
The bytes follow the zarr v3 spec (``bytes`` + ``blosc`` codecs,
``sharding_indexed`` with a crc32c index at the end); tests read them back
with zarr.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import google_crc32c
import numcodecs
import numpy as np
import zarr
from zarr.codecs import BloscCodec

from . import lock

FORMAT = "shadowmap-pairs"
FORMAT_VERSION = 1
MANIFEST = "dataset.json"
ZARR_DIR = "pairs.zarr"
MARKER_DIR = "build"
_EMPTY = np.uint64(2**64 - 1)
# Images are ~20 kB: blosc's thread pool costs more than it saves (and the
# Rust core already uses every core), so blosc runs in the calling thread.
numcodecs.blosc.use_threads = False


class StoreError(RuntimeError):
    """A dataset directory that is foreign, corrupted or inconsistent."""


class StoreBusy(StoreError):
    """Another builder holds the store's lock."""


class _Raced(Exception):
    """Another builder created the store first."""


@dataclass(frozen=True)
class Field:
    """One per-pair array: ``shape`` excludes the pair axis.

    ``image`` fields are sharded (one shard per build chunk) with one inner
    chunk per (H, W) image, so a single view of a single pair is read alone.
    """

    name: str
    shape: tuple[int, ...]
    dtype: str
    image: bool = False

    def fill(self) -> Any:
        kind = np.dtype(self.dtype).kind
        return {"f": float("nan"), "b": False}.get(kind, -1)


@dataclass(frozen=True)
class Compression:
    """Blosc settings for every array (see docs/dataset.md for the measurements)."""

    cname: str = "lz4"
    clevel: int = 5
    shuffle: str = "shuffle"

    def numcodec(self) -> numcodecs.Blosc:
        shuffle = {"noshuffle": 0, "shuffle": 1, "bitshuffle": 2}[self.shuffle]
        return numcodecs.Blosc(cname=self.cname, clevel=self.clevel, shuffle=shuffle, blocksize=0)


def _atomic_write(path: Path, data: bytes) -> None:
    """Write then rename, fsynced: the file is either absent, old, or complete."""
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class PairStore:
    """A dataset directory: manifest, zarr arrays, chunk markers."""

    def __init__(self, root: Path, manifest: dict[str, Any]):
        self.root = Path(root)
        self.manifest = manifest
        self.fields = {
            f["name"]: Field(**{**f, "shape": tuple(f["shape"])}) for f in manifest["fields"]
        }
        self.chunk = int(manifest["chunk"])
        self.n_slots = int(manifest["n_slots"])
        self.n_chunks = -(-self.n_slots // self.chunk)
        self.compression = Compression(**manifest["compression"])
        self._codec = self.compression.numcodec()
        self._lock_fd = -1

    # -- creation and opening -------------------------------------------------

    @classmethod
    def create(
        cls,
        root: Path,
        fields: list[Field],
        n_slots: int,
        chunk: int,
        spec: dict[str, Any],
        attrs: dict[str, Any],
        compression: Compression = Compression(),
    ) -> PairStore:
        """A new, empty store at ``root`` (absent or an empty directory).

        Built in a sibling temporary directory and renamed into place, so a
        kill during creation leaves no half-made store behind. The new store
        is born locked (the lock file moves with the rename); see :meth:`lock`.
        """
        root = Path(root)
        if root.exists() and (not root.is_dir() or any(root.iterdir())):
            raise StoreError(f"{root}: exists and is not empty")
        if n_slots < 1 or chunk < 1:
            raise ValueError(f"need n_slots >= 1 and chunk >= 1, got {n_slots}, {chunk}")
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "spec": spec,
            "n_slots": n_slots,
            "chunk": chunk,
            "fields": [asdict(f) for f in fields],
            "compression": asdict(compression),
        }
        tmp = root.with_name(f".{root.name}.creating-{os.getpid()}")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        fd = lock.acquire(tmp)
        try:
            cls._fill(tmp, manifest, fields, n_slots, chunk, attrs, compression)
            root.parent.mkdir(parents=True, exist_ok=True)
            os.rename(tmp, root)  # atomically replaces an empty directory only
        except BaseException as e:
            os.close(fd)
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(e, OSError) and e.errno in (errno.ENOTEMPTY, errno.EEXIST):
                raise _Raced(str(root)) from e
            raise
        _fsync_dir(root.parent)
        store = cls(root, manifest)
        store._lock_fd = fd
        return store

    @staticmethod
    def _fill(
        tmp: Path,
        manifest: dict[str, Any],
        fields: list[Field],
        n_slots: int,
        chunk: int,
        attrs: dict[str, Any],
        compression: Compression,
    ) -> None:
        group = zarr.open_group(
            tmp / ZARR_DIR,
            mode="w",
            attributes={"shadowmap": {"format": FORMAT, "format_version": FORMAT_VERSION, **attrs}},
        )
        for f in fields:
            blosc = BloscCodec(
                cname=compression.cname,
                clevel=compression.clevel,
                shuffle=compression.shuffle,
                typesize=np.dtype(f.dtype).itemsize,
            )
            if f.image:
                inner = (1,) * (1 + len(f.shape) - 2) + f.shape[-2:]
                group.create_array(
                    f.name,
                    shape=(n_slots, *f.shape),
                    dtype=f.dtype,
                    chunks=inner,
                    shards=(chunk, *f.shape),
                    compressors=blosc,
                    fill_value=f.fill(),
                )
            else:
                group.create_array(
                    f.name,
                    shape=(n_slots, *f.shape),
                    dtype=f.dtype,
                    chunks=(chunk, *f.shape),
                    compressors=blosc,
                    fill_value=f.fill(),
                )
        (tmp / MARKER_DIR).mkdir()
        _atomic_write(tmp / MANIFEST, json.dumps(manifest, indent=1).encode())

    @classmethod
    def open(cls, root: Path) -> PairStore:
        """An existing store; anything that is not one of ours is refused."""
        root = Path(root)
        path = root / MANIFEST
        if not path.is_file():
            raise StoreError(f"{root}: not a shadowmap dataset (no {MANIFEST}); refusing to use it")
        try:
            manifest = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise StoreError(f"{path}: unreadable manifest ({e}); the store is corrupted") from e
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise StoreError(f"{path}: not a {FORMAT} manifest; refusing to use {root}")
        if manifest.get("format_version") != FORMAT_VERSION:
            raise StoreError(
                f"{path}: format version {manifest.get('format_version')}, this shadowmap "
                f"reads {FORMAT_VERSION}"
            )
        for key in ("spec", "n_slots", "chunk", "fields", "compression"):
            if key not in manifest:
                raise StoreError(f"{path}: manifest lacks '{key}'; the store is corrupted")
        store = cls(root, manifest)
        for name in store.fields:
            meta = root / ZARR_DIR / name / "zarr.json"
            if not meta.is_file():
                raise StoreError(f"{root}: array '{name}' is missing; the store is corrupted")
            try:  # zarr's own error would name no file
                json.loads(meta.read_bytes())
            except (OSError, ValueError) as e:
                raise StoreError(f"{meta}: unreadable ({e}); the store is corrupted") from e
        if not (root / MARKER_DIR).is_dir():
            raise StoreError(f"{root}: '{MARKER_DIR}/' is missing; the store is corrupted")
        return store

    def lock(self) -> None:
        """Take the builder's lock (``build.lock``, an OS lock the kernel drops
        when this process dies), else :class:`StoreBusy` naming the holder."""
        if self._lock_fd < 0:
            try:
                self._lock_fd = lock.acquire(self.root)
            except lock.Busy as e:
                who = f"PID {e.pid}" if e.pid is not None else "another process"
                raise StoreBusy(
                    f"{self.root}: busy, another build ({who}) holds {e.path}; "
                    "wait for it to finish or stop it, then run the same command again"
                ) from None

    def unlock(self) -> None:
        if self._lock_fd >= 0:
            os.close(self._lock_fd)
            self._lock_fd = -1

    def group(self, mode: str = "r") -> zarr.Group:
        return zarr.open_group(self.root / ZARR_DIR, mode=mode)

    # -- chunks ---------------------------------------------------------------

    def slots(self, k: int) -> range:
        return range(k * self.chunk, min((k + 1) * self.chunk, self.n_slots))

    def chunk_key(self, field: Field, k: int) -> str:
        return "/".join([field.name, "c", str(k)] + ["0"] * len(field.shape))

    def _marker(self, k: int) -> Path:
        return self.root / MARKER_DIR / f"chunk-{k:06d}.json"

    def encode_chunk(self, field: Field, values: np.ndarray) -> bytes:
        """Storage bytes of chunk ``k`` of ``field`` for ``values`` (count <= C pairs)."""
        full = np.full((self.chunk, *field.shape), field.fill(), dtype=field.dtype)
        full[: len(values)] = values
        if not field.image:
            return bytes(self._codec.encode(np.ascontiguousarray(full)))
        # Shard: inner chunks (one image each) in C order, then the index.
        images = full.reshape(-1, *field.shape[-2:])
        per_pair = len(images) // self.chunk
        index = np.full((len(images), 2), _EMPTY, dtype="<u8")
        parts, offset = [], 0
        for i in range(len(values) * per_pair):
            b = bytes(self._codec.encode(images[i]))
            parts.append(b)
            index[i] = (offset, len(b))
            offset += len(b)
        index_bytes = index.tobytes()
        crc = np.uint32(google_crc32c.value(index_bytes)).astype("<u4").tobytes()
        return b"".join(parts) + index_bytes + crc

    def write_chunk(self, k: int, arrays: dict[str, np.ndarray], record: dict[str, Any]) -> None:
        """Write chunk ``k`` (every field), then mark it complete atomically.

        Until the marker exists the chunk counts as not done and is redone,
        so a kill at any point leaves no half-written pair that counts.
        """
        if not 0 <= k < self.n_chunks:
            raise ValueError(f"chunk {k} out of range 0..{self.n_chunks - 1}")
        if set(arrays) != set(self.fields):
            raise ValueError(
                f"chunk {k}: fields {sorted(arrays)} do not match the store's {sorted(self.fields)}"
            )
        count = {len(a) for a in arrays.values()}
        if len(count) != 1 or next(iter(count)) > len(self.slots(k)):
            raise ValueError(f"chunk {k}: arrays of lengths {count}, at most {len(self.slots(k))}")
        files = {}
        for name, field in self.fields.items():
            values = np.asarray(arrays[name])
            if values.shape[1:] != field.shape:
                raise ValueError(
                    f"chunk {k}: '{name}' has shape {values.shape[1:]}, want {field.shape}"
                )
            data = self.encode_chunk(field, values)
            key = self.chunk_key(field, k)
            path = self.root / ZARR_DIR / key
            path.parent.mkdir(parents=True, exist_ok=True)
            _atomic_write(path, data)
            files[key] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
        marker = {"chunk": k, "count": next(iter(count)), "files": files, **record}
        _atomic_write(self._marker(k), json.dumps(marker).encode())
        _fsync_dir(self._marker(k).parent)

    def completed(self, verify: bool = True) -> dict[int, dict[str, Any]]:
        """Markers of completed chunks; with ``verify`` every file is checked
        against the size and hash its marker recorded (a mismatch is corruption)."""
        done = {}
        for path in sorted((self.root / MARKER_DIR).glob("chunk-*.json")):
            try:
                marker = json.loads(path.read_text())
                k = int(marker["chunk"])
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise StoreError(
                    f"{path}: unreadable chunk marker ({e}); the store is corrupted"
                ) from e
            if path.name != f"chunk-{k:06d}.json" or not 0 <= k < self.n_chunks:
                raise StoreError(f"{path}: marker for chunk {k} does not belong here")
            if verify:
                self._verify(k, marker)
            done[k] = marker
        return done

    def _verify(self, k: int, marker: dict[str, Any]) -> None:
        expected = {self.chunk_key(f, k) for f in self.fields.values()}
        if set(marker.get("files", {})) != expected:
            raise StoreError(
                f"chunk {k}: marker lists {sorted(marker.get('files', {}))}, "
                f"want {sorted(expected)}"
            )
        for key, info in marker["files"].items():
            path = self.root / ZARR_DIR / key
            try:
                data = path.read_bytes()
            except OSError as e:
                raise StoreError(
                    f"chunk {k}: {path} unreadable ({e}); the store is corrupted"
                ) from e
            if len(data) != info["bytes"] or hashlib.sha256(data).hexdigest() != info["sha256"]:
                raise StoreError(
                    f"chunk {k}: {path} does not match its marker; the store is corrupted"
                )

    def check_files(self) -> None:
        """For a finished store: every chunk is marked and each of its files is
        present at its recorded size (one stat per file), else :class:`StoreError`
        naming the array and chunk. zarr would read a missing chunk as its fill
        value (NaN images) without a word."""
        done = self.completed(verify=False)
        for k in range(self.n_chunks):
            if k not in done:
                raise StoreError(
                    f"{self.root}: chunk {k} has no marker {self._marker(k)}; the store is damaged"
                )
            for name, field in self.fields.items():
                key = self.chunk_key(field, k)
                path = self.root / ZARR_DIR / key
                want = done[k]["files"].get(key, {}).get("bytes")
                try:
                    size = path.stat().st_size
                except FileNotFoundError:
                    size = None
                if size is None or size != want:
                    what = "is missing" if size is None else f"has {size} bytes, not {want}"
                    raise StoreError(
                        f"{self.root}: array '{name}', chunk {k}: {path} {what}; the store is "
                        "damaged (restore it from a copy or rebuild into a new --out)"
                    )

    def remove_stale(self) -> int:
        """Delete temporary files a killed writer left behind; returns how many."""
        n = 0
        for path in self.root.rglob("*.tmp-*"):
            path.unlink(missing_ok=True)
            n += 1
        return n

    def valid_slots(self) -> np.ndarray:
        """Indices of the slots that hold a pair (completed chunks only)."""
        if "valid" in self.fields:
            return np.flatnonzero(self.group()["valid"][:])
        return np.arange(self.n_slots)
