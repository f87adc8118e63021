"""The paper's study: train every variant with one budget, then evaluate them side by side."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from shadowmap.hand import JOINT_NAMES

from .data import open_split
from .evaluate import KeypointFn, RetargetFn, compare, predict, shadow_keypoints
from .exported import load_model
from .protocols import protocol_label
from .runs import DONE_FILE, Run, run_started
from .teacher import AUTO_TEACHER
from .train import TrainConfig, train
from .variants import ALL_VARIANTS, SINGLE_ROBOT


def keypoints_for(run: Run, hand: Any = None) -> KeypointFn | None:
    """Shadow FK if the run predicts the Shadow hand's joints, else None (no keypoint metrics)."""
    return shadow_keypoints(hand) if tuple(run.space.names) == JOINT_NAMES else None


def _unique_names(runs: list[Run]) -> None:
    seen: dict[str, int] = {}
    for r in runs:
        n = r.name
        seen[n] = seen.get(n, 0) + 1
        if seen[n] > 1:
            r.config = {**r.config, "name": f"{n}#{seen[n]}"}


def evaluate_runs(
    runs: Sequence[str | Path],
    data: str,
    out: str | Path,
    split: str = "test",
    batch_size: int = 256,
    keypoint_fn: KeypointFn | None = None,
    retarget: RetargetFn | None = None,
) -> list[dict[str, Any]]:
    """Scores of `runs` on one dataset's split, written into `out`."""
    scored = evaluate_datasets(runs, [data], out, split, batch_size, keypoint_fn, retarget)
    return next(iter(scored.values()))


def _label(data: str, seen: set[str]) -> str:
    # A joined set ("a,b") is named by all its parts, not by its last path's name.
    parts = [p for p in data.split(",") if p]
    names = [p.replace(":", "-") if p.startswith("fake:") else Path(p).name for p in parts]
    base = "+".join(n for n in names if n) or "data"
    label, k = base, 1
    while label in seen:
        k += 1
        label = f"{base}#{k}"
    seen.add(label)
    return label


def evaluate_datasets(
    runs: Sequence[str | Path],
    datas: Sequence[str],
    out: str | Path,
    split: str = "test",
    batch_size: int = 256,
    keypoint_fn: KeypointFn | None = None,
    retarget: RetargetFn | None = None,
    exclude_subjects: Sequence[int] = (),
    rolls: Sequence[float] = (),
) -> dict[str, list[dict[str, Any]]]:
    """Scores of `runs` on each dataset's split, labelled by its protocol.

    One dataset writes into `out`; several write `out/<label>/` each and
    `out/table.md` with every dataset's tables. Returns label -> results.
    `exclude_subjects` leaves those subjects out of every dataset's split,
    and each table's title says so. `rolls` (degrees) averages each run
    over those camera rolls of every crop (`evaluate.predict`).
    """
    if not datas:
        raise ValueError("evaluate: no dataset given")
    loaded = [load_model(r) for r in runs]
    _unique_names(loaded)
    kfn = keypoint_fn if keypoint_fn is not None else keypoints_for(loaded[0])
    if kfn is None:
        print("keypoint metrics skipped: the runs do not predict the Shadow hand's joints")
    out, seen, scored, tables = Path(out), set(), {}, []
    for data in datas:
        label = _label(data, seen)
        ds = open_split(data, split, train=False, exclude_subjects=exclude_subjects)
        preds = [predict(r, ds, batch_size, retarget, rolls) for r in loaded]
        where = out if len(datas) == 1 else out / label
        protocol = protocol_label(getattr(ds, "protocol", None), getattr(ds, "motion", None))
        title = label
        if exclude_subjects:
            title += f" without subjects {sorted(exclude_subjects)}"
        scored[label] = compare(preds, where, kfn, protocol, title=title, split=split)
        tables.append((where / "table.md").read_text())
    if len(datas) > 1:
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.md").write_text("\n".join(tables))
    return scored


def run_study(
    data: str,
    out: str | Path,
    variants: Sequence[str] = ALL_VARIANTS,
    retarget: RetargetFn | None = None,
    **common: Any,
) -> list[dict[str, Any]]:
    """Train (or finish) `out/runs/<variant>` per variant alike, then evaluate into `out/eval`.

    Two-branch variants train both branches together (the paper's protocol)
    unless `teacher="auto"`: then single-robot trains first and is every
    other variant's frozen teacher.
    """
    unknown = [v for v in variants if v not in ALL_VARIANTS]
    if unknown:
        raise ValueError(f"unknown variants {unknown}; choose from {list(ALL_VARIANTS)}")
    out = Path(out)
    common.setdefault("teacher", "")
    if common["teacher"] == AUTO_TEACHER and SINGLE_ROBOT in variants:
        variants = [SINGLE_ROBOT, *(v for v in variants if v != SINGLE_ROBOT)]
    run_dirs = []
    for v in variants:
        rd = out / "runs" / v
        run_dirs.append(rd)
        if (rd / DONE_FILE).is_file():
            print(f"{v}: already trained, kept")
        else:
            print(f"{v}: training")
            train(
                TrainConfig.from_dict(
                    {**common, "data": data, "out": str(rd), "variant": v, "name": v}
                ),
                resume=run_started(rd),
            )
        if v == SINGLE_ROBOT and common["teacher"] == AUTO_TEACHER:
            common["teacher"] = str(rd)  # the others' teacher
    return evaluate_runs(run_dirs, data, out / "eval", retarget=retarget)
