"""The training choices, without torch: variant names and table, the output bounds.

The CLI builds its options (``--variant``, ``--bound``) from these, so
``shadowmap --help`` and ``shadowmap train --help`` run without torch installed.
"""

from __future__ import annotations

from dataclasses import dataclass

BOUND_MODES = ("sigmoid", "clamp")  # models.Bounded
# keypose's joint loss (learning/keypose.py)
JOINT_LOSSES = ("mse", "l1", "huber", "l1-worst", "l1-worst-mean")
#: the worst joint's weight in ``l1-worst`` (keypose.worst_joint_l1): of 0.25, 0.5, 1 and 2
#: the best under 0.2 rad on validation; a higher weight trades mean error for nothing
#: (studies/worst_joint.py)
WORST_WEIGHT = 0.25
ONNX_WEIGHTS = ("float32", "int8")  # export --weights (learning/quantize.py)


@dataclass(frozen=True)
class Variant:
    name: str
    human: bool  # trains a human (student) branch
    robot: bool  # trains a robot (teacher) branch
    consistency: str | None  # "hard", "soft" or None
    point: str | None  # "early", "late" or None

    @property
    def two_branch(self) -> bool:
        """Student and teacher both: the variants a teacher can teach."""
        return self.human and self.robot

    @property
    def shared_layers(self) -> tuple[str, ...]:
        """Branch layers after the alignment point: one module for both with `share_head`."""
        return ("hidden", "last") if self.point == "early" else ("last",)


VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("single-human", True, False, None, None),
        Variant("single-robot", False, True, None, None),
        Variant("hard-early", True, True, "hard", "early"),
        Variant("hard-late", True, True, "hard", "late"),
        Variant("soft-early", True, True, "soft", "early"),
        Variant("soft-late", True, True, "soft", "late"),
    )
}
HANDIK = "handik"
KEYPOSE = "keypose"  # dense keypoints, then a learned joint head (learning/keypose.py)
SINGLE_ROBOT = "single-robot"  # the teacher
ALL_VARIANTS = (*VARIANTS, HANDIK, KEYPOSE)


def get_variant(name: str) -> Variant:
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown variant {name!r}; choose one of {list(ALL_VARIANTS)}") from None
