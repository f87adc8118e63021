"""The pair store's schema: one field list for every producer (docs/dataset.md).

Per pair: ``human`` (size, size) and ``robot`` (views, size, size) crops in
the network encoding, ``joints`` (24,) rad in JOINT_NAMES order,
``human_keypoints`` (21, 3) mm camera frame, ``human_center`` (3,) the crop
centre, ``robot_keypoints`` (20, 3) m palm frame, the source's ``subject``
and ``source_index``, and the labelling's bookkeeping: ``valid`` (false for
an empty slot), the retargeting ``residual``, ``iterations`` and
``converged``, and the label pose's ``min_distance`` (m, self-collision).
"""

from __future__ import annotations

from .store import Field


def pair_fields(size: int, views: int) -> list[Field]:
    return [
        Field("human", (size, size), "float16", image=True),
        Field("robot", (views, size, size), "float16", image=True),
        Field("joints", (24,), "float32"),
        Field("human_keypoints", (21, 3), "float32"),
        Field("human_center", (3,), "float32"),
        Field("robot_keypoints", (20, 3), "float32"),
        Field("subject", (), "int32"),
        Field("source_index", (), "int64"),
        Field("valid", (), "bool"),
        Field("residual", (), "float32"),
        Field("iterations", (), "int32"),
        Field("converged", (), "bool"),
        Field("min_distance", (), "float32"),
    ]
