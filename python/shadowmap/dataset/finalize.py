"""The end of a build: summary, splits (protocol ``subject`` or ``frame``), figures.

Everything here is recomputed from the store (markers and arrays), so it is
the same after a resumed build as after an uninterrupted one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .splits import assign_frames, assign_subjects, default_protocol, split_indices
from .store import ZARR_DIR, PairStore, _atomic_write

SUMMARY = "summary.json"


def _disk_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _stats(values: np.ndarray) -> dict[str, float]:
    v = values[np.isfinite(values)].astype(np.float64)
    if len(v) == 0:
        return {"count": 0}
    p50, p95 = np.percentile(v, [50, 95])
    return {"count": len(v), "mean": v.mean(), "p50": p50, "p95": p95, "max": v.max()}


def finalize(store: PairStore, seconds: float, resumed: int = 0) -> dict[str, Any]:
    """Summary of the store; when every chunk is done, also splits, figures
    and ``summary.json`` (and the same in the zarr root attributes)."""
    done = store.completed(verify=False)
    complete = len(done) == store.n_chunks
    rejects: dict[str, int] = {}
    for m in done.values():
        for reason, n in m["rejects"].items():
            rejects[reason] = rejects.get(reason, 0) + n
    pairs = sum(m["count"] for m in done.values())
    chunk_seconds = sum(m["seconds"] for m in done.values())
    summary: dict[str, Any] = {
        "complete": complete,
        "pairs": pairs,
        "slots": store.n_slots,
        "chunks_done": len(done),
        "chunks": store.n_chunks,
        "chunks_resumed": resumed,
        "attempts": sum(m["attempts"] for m in done.values()),
        "rejects": dict(sorted(rejects.items())),
        "seconds": round(seconds, 3),
        "chunk_seconds": round(chunk_seconds, 3),
        "bytes": _disk_bytes(store.root / ZARR_DIR),
    }
    summary["bytes_per_pair"] = round(summary["bytes"] / max(pairs, 1), 1)
    if not complete:
        return summary
    group = store.group("r+")
    valid = group["valid"][:] if "valid" in store.fields else np.ones(store.n_slots, bool)
    stats = {}
    for name, f in store.fields.items():
        if not f.image and f.shape == () and np.dtype(f.dtype).kind == "f":
            stats[name] = _stats(group[name][:][valid])
        elif not f.image and f.shape == () and np.dtype(f.dtype).kind == "b" and name != "valid":
            stats[name] = {
                "fraction_true": float(group[name][:][valid].mean()) if valid.any() else 0.0
            }
    summary["stats"] = stats
    if "subject" in store.fields:
        summary.update(_splits(store.manifest["spec"], group["subject"][:], valid))
    summary = json.loads(json.dumps(summary, default=float))  # numpy scalars -> JSON
    group.attrs["shadowmap"] = {**group.attrs["shadowmap"], "summary": summary}
    _atomic_write(store.root / SUMMARY, json.dumps(summary, indent=1).encode())
    from .report import contact_sheet, joint_histograms

    if "human" in store.fields and "robot" in store.fields:
        contact_sheet(store, store.root / "contact_sheet.png")
    if "joints" in store.fields:
        joint_histograms(store, store.root / "joint_histograms.png")
    return summary


def _splits(spec: dict[str, Any], subjects: np.ndarray, valid: np.ndarray) -> dict[str, Any]:
    """The summary's split record: protocol, seed and per split its pairs (and subjects)."""
    protocol, seed = default_protocol(spec), int(spec.get("seed", 0))
    out: dict[str, Any] = {"protocol": protocol, "split_seed": seed}
    if protocol == "subject" and (subjects[valid] < 0).any():
        # BigHand folders without subject ids (HANDS2017 layout) cannot hold people out.
        out["protocol"] = "frame"
        out["protocol_note"] = "subject split asked for, but some pairs have no subject id"
    if out["protocol"] == "frame":
        parts = assign_frames(valid, seed=seed)
        out["splits"] = {
            name: {"pairs": len(p), "subjects": sorted(int(s) for s in np.unique(subjects[p]))}
            for name, p in parts.items()
        }
        return out
    assignment = assign_subjects(subjects[valid], seed=seed)
    out["splits"] = {
        name: {"subjects": ids, "pairs": len(split_indices(subjects, assignment, name, valid))}
        for name, ids in assignment.items()
    }
    return out


def load_summary(root: Path) -> dict[str, Any] | None:
    path = Path(root) / SUMMARY
    return json.loads(path.read_text()) if path.is_file() else None
