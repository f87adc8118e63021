"""Paired human/robot depth datasets: zarr stores, builds, the PyTorch Dataset."""

from .build import ChunkResult, Producer, build
from .splits import assign_subjects, split_indices
from .store import Compression, Field, PairStore, StoreBusy, StoreError

__all__ = [
    "ChunkResult",
    "Compression",
    "Field",
    "PairStore",
    "Producer",
    "StoreBusy",
    "StoreError",
    "assign_subjects",
    "build",
    "split_indices",
]
