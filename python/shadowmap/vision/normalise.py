"""The one depth normalisation of hand crops.

Human images (depth in mm) and robot renders (depth in m) both pass through
:func:`normalize_depth`, so the network sees the same encoding for both.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: The encoding of "no hand here": no data, or beyond the cube's far face.
BACKGROUND = 1.0


def normalize_depth(depth: ArrayLike, center_z: float, cube_z: float) -> NDArray[np.float32]:
    """Depth crop to the network encoding: ``(d - z) / (cube_z / 2)`` in [-1, 1].

    ``depth`` and ``center_z``/``cube_z`` share one unit; 0 means no data and
    becomes background (+1), as do depths beyond the cube's far face. Depths
    in front of the near face are clipped to -1.
    """
    d = np.asarray(depth, dtype=np.float32)
    if not (np.isfinite(center_z) and center_z > 0 and np.isfinite(cube_z) and cube_z > 0):
        raise ValueError(f"normalize_depth: bad centre depth {center_z} or cube {cube_z}")
    half = np.float32(cube_z / 2.0)
    out = (d - np.float32(center_z)) / half
    out = np.clip(out, -1.0, 1.0)
    out[(d <= 0) | ~np.isfinite(d)] = BACKGROUND
    return out.astype(np.float32, copy=False)
