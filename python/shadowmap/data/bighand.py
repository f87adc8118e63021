"""BigHand2.2M conventions: joint order and camera (the reader is built on these)."""

from __future__ import annotations

from .camera import BIGHAND_INTRINSICS

#: BigHand2.2M joint order (REFERENCE section 4); thumb MCP/PIP/DIP are
#: anatomically CMC/MCP/IP.
BIGHAND_JOINTS: tuple[str, ...] = (
    "Wrist", "TMCP", "IMCP", "MMCP", "RMCP", "PMCP",
    "TPIP", "TDIP", "TTIP", "IPIP", "IDIP", "ITIP",
    "MPIP", "MDIP", "MTIP", "RPIP", "RDIP", "RTIP",
    "PPIP", "PDIP", "PTIP",
)  # fmt: skip

__all__ = ["BIGHAND_INTRINSICS", "BIGHAND_JOINTS"]
