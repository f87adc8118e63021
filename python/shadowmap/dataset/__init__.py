"""Paired human/robot depth datasets: zarr stores, builds, the PyTorch Dataset."""

from .build import ChunkResult, Producer, build
from .splits import PROTOCOLS, assign_frames, assign_subjects, split_indices, split_slots
from .store import Compression, Field, PairStore, StoreBusy, StoreError

__all__ = [
    "PROTOCOLS",
    "ChunkResult",
    "Compression",
    "Field",
    "PairStore",
    "Producer",
    "StoreBusy",
    "StoreError",
    "assign_frames",
    "assign_subjects",
    "build",
    "split_indices",
    "split_slots",
]
