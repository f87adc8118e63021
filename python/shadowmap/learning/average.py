"""A weight average of trained runs: one model whose every weight is the
(weighted) mean of the same weight in runs of one architecture.

Runs fine-tuned from one another (or from one start) lie in one basin of the
loss, and their average there often scores better than each ("model soups",
Wortsman et al., ICML 2022; "SWA", Izmailov et al., UAI 2018) at no cost at
inference: it is one model of the same size. Runs of other architectures,
joint spaces or variants are refused. GroupNorm (keypose) has no running
statistics; a BatchNorm's running mean and variance are averaged like weights,
and its batch counter keeps the first run's value.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from .runs import (
    BEST,
    DONE_FILE,
    LAST,
    checkpoint_file,
    load_run_checkpoint,
    save_atomic,
    write_config,
)

#: What must match between the runs for their weights to mean the same thing.
_SAME = ("joint_space", "branch")


def average_runs(
    runs: Sequence[str | Path],
    out: str | Path,
    weights: Sequence[float] | None = None,
    which: str = BEST,
) -> dict[str, Any]:
    """Write the weight average of ``runs`` (run folders, or .pt checkpoints in
    them; a folder gives its ``which`` checkpoint, else its last) as a run folder
    ``out`` that `load_run`, `shadowmap export` and ``--init`` read. ``weights``:
    one non-negative number per run (normalised; default equal). Returns the
    record written to ``out/done.json``."""
    if len(runs) < 2:
        raise ValueError(f"averaging needs at least two runs, got {len(runs)}")
    w = [1.0] * len(runs) if weights is None else [float(x) for x in weights]
    if len(w) != len(runs):
        raise ValueError(f"{len(w)} weights for {len(runs)} runs: give one per run")
    if any(not (x >= 0) for x in w) or sum(w) <= 0:  # `not >=` also catches NaN
        raise ValueError(f"weights must be non-negative with a positive sum, got {w}")
    w = [x / sum(w) for x in w]
    out = Path(out)
    if (out / BEST).exists() or (out / LAST).exists():
        raise ValueError(f"{out} already holds a run: give a new --out")
    files = [checkpoint_file(r, which) for r in runs]
    cks = [load_run_checkpoint(f) for f in files]
    first = cks[0]
    for f, ck in zip(files[1:], cks[1:], strict=True):
        if ck["config"].get("variant") != first["config"].get("variant"):
            raise ValueError(
                f"{f}: a {ck['config'].get('variant')} run, {files[0]} a "
                f"{first['config'].get('variant')} one: only runs of one variant average"
            )
        for key in _SAME:
            if ck[key] != first[key]:
                raise ValueError(f"{f}: its {key} differs from {files[0]}'s")
        if ck["config"].get("model") != first["config"].get("model"):
            raise ValueError(f"{f}: its model settings differ from {files[0]}'s")
        if ck["model"].keys() != first["model"].keys():
            raise ValueError(f"{f}: its weights are not named as {files[0]}'s")
    model: dict[str, torch.Tensor] = {}
    for name, t0 in first["model"].items():
        ts = [ck["model"][name] for ck in cks]
        if any(t.shape != t0.shape for t in ts):
            raise ValueError(f"weight {name!r} has shapes {[tuple(t.shape) for t in ts]}")
        if t0.is_floating_point():
            acc = torch.stack([wi * t.double() for wi, t in zip(w, ts, strict=True)]).sum(0)
            model[name] = acc.to(t0.dtype)
        else:  # counters (BatchNorm's num_batches_tracked)
            model[name] = t0.clone()
    sources = [str(f) for f in files]
    config = {**first["config"], "out": str(out)}
    state = {
        "epoch": -1,
        "config": config,
        "joint_space": first["joint_space"],
        "branch": first["branch"],
        "model": model,
        "metrics": {},
        "averaged_from": sources,
        "average_weights": w,
    }
    out.mkdir(parents=True, exist_ok=True)
    save_atomic(state, out / BEST)
    write_config(out, config)
    done = {"reason": f"weight average of {len(files)} runs", "runs": sources, "weights": w}
    (out / DONE_FILE).write_text(json.dumps(done, indent=1) + "\n")
    return done
