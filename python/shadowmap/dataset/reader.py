"""Fast random reads of single images from the store's sharded image arrays.

zarr-python costs about a millisecond per inner chunk; a training loader
needs tens of microseconds. This reads the zarr v3 shard index (checked
with its crc32c) and the one inner chunk an image lives in, then decodes it
with blosc: the same bytes zarr reads, without its machinery.
"""

from __future__ import annotations

import os
from pathlib import Path

import google_crc32c
import numcodecs
import numpy as np

from .store import ZARR_DIR, Field, PairStore, StoreError

_EMPTY = np.uint64(2**64 - 1)


class ImageReader:
    """Reads image ``(pair, *view)`` of one sharded field; safe to use after fork."""

    def __init__(self, store: PairStore, name: str):
        field = store.fields.get(name)
        if field is None or not field.image:
            raise ValueError(f"'{name}' is not an image field of {store.root}")
        self.field: Field = field
        self.dir = store.root / ZARR_DIR
        self.chunk = store.chunk
        self.per_pair = int(np.prod(field.shape[:-2], dtype=np.int64))
        self.image_shape = field.shape[-2:]
        self._n_index = self.chunk * self.per_pair
        self._index: dict[int, np.ndarray] = {}
        self._fds: dict[int, int] = {}
        self._pid = os.getpid()
        self._key = [name, "c"]
        self._zeros = "/".join(["0"] * len(field.shape))

    def _fd(self, k: int) -> int:
        if os.getpid() != self._pid:  # forked DataLoader worker: own descriptors
            self._fds, self._index, self._pid = {}, {}, os.getpid()
        fd = self._fds.get(k)
        if fd is None:
            path = Path(self.dir, *self._key, str(k), self._zeros)
            try:
                fd = os.open(path, os.O_RDONLY)
            except FileNotFoundError:
                fd = -1
            self._fds[k] = fd
        return fd

    def _shard_index(self, k: int, fd: int) -> np.ndarray:
        index = self._index.get(k)
        if index is None:
            size = self._n_index * 16 + 4
            end = os.fstat(fd).st_size
            raw = os.pread(fd, size, end - size)
            if (
                len(raw) != size
                or np.uint32(google_crc32c.value(raw[:-4])).astype("<u4").tobytes() != raw[-4:]
            ):
                raise StoreError(f"{self.field.name}: shard {k} has a corrupt index")
            index = np.frombuffer(raw[:-4], dtype="<u8").reshape(-1, 2)
            self._index[k] = index
        return index

    def read(self, pair: int, view: int = 0) -> np.ndarray:
        """One (H, W) image; NaN where the slot holds no pair (``valid`` false)."""
        k, r = divmod(int(pair), self.chunk)
        if not 0 <= view < self.per_pair:
            raise IndexError(f"view {view} out of range 0..{self.per_pair - 1}")
        fd = self._fd(k)
        if fd < 0:  # a missing shard is damage, not an empty slot
            path = Path(self.dir, *self._key, str(k), self._zeros)
            raise StoreError(f"array '{self.field.name}', chunk {k}: {path} is missing")
        offset, nbytes = self._shard_index(k, fd)[r * self.per_pair + view]
        if offset == _EMPTY:
            return np.full(self.image_shape, np.nan, dtype=self.field.dtype)
        data = os.pread(fd, int(nbytes), int(offset))
        out = np.frombuffer(numcodecs.blosc.decompress(data), dtype=self.field.dtype)
        return out.reshape(self.image_shape)

    def read_pair(self, pair: int) -> np.ndarray:
        """All images of one pair, shaped like the field."""
        imgs = [self.read(pair, v) for v in range(self.per_pair)]
        return np.stack(imgs).reshape(self.field.shape)

    def close(self) -> None:
        if os.getpid() == self._pid:
            for fd in self._fds.values():
                if fd >= 0:
                    os.close(fd)
        self._fds, self._index = {}, {}

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_fds": {}, "_index": {}}
