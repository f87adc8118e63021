"""Human hand data: BigHand2.2M, synthetic hands, sensor noise (crops: ``shadowmap.vision``)."""

from .bighand import (
    BIGHAND_JOINTS,
    BigHandFormatError,
    BigHandFrame,
    BigHandReader,
    BigHandWriter,
    write_bighand,
)
from .human_hand import HandParams, HumanHand
from .noise import DepthNoise
from .synthetic import SyntheticFrames, SyntheticHands, Viewpoints

__all__ = [
    "BIGHAND_JOINTS",
    "BigHandFormatError",
    "BigHandFrame",
    "BigHandReader",
    "BigHandWriter",
    "DepthNoise",
    "HandParams",
    "HumanHand",
    "SyntheticFrames",
    "SyntheticHands",
    "Viewpoints",
    "write_bighand",
]
