"""Building a dataset: fixed chunk assignment, resume, workers, summary.

The work is split into build chunks of ``chunk`` slots; chunk ``k`` is a pure
function of the producer's spec and ``k`` (its own random stream), so the
arrays are bit-identical whatever runs them: one process, a process pool or a
Dask cluster. A chunk counts as done only once its marker is written (after
its files), so a build killed at any moment redoes exactly the unmarked
chunks when started again.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .lock import remove_stale_creations
from .store import Field, PairStore, StoreError, _Raced


@dataclass
class ChunkResult:
    """What a producer made for one chunk: at most ``capacity`` accepted pairs."""

    arrays: dict[str, np.ndarray]
    rejects: dict[str, int] = field(default_factory=dict)
    attempts: int = 0


class Producer(Protocol):
    """Makes the pairs of one chunk. Must pickle (it travels to workers) and
    be deterministic in (``spec()``, ``k``); heavy state is built lazily."""

    fields: list[Field]
    n_slots: int

    def spec(self) -> dict[str, Any]:
        """Everything the arrays depend on (JSON); a resume must match it."""
        ...

    def attrs(self) -> dict[str, Any]:
        """Metadata stored in the zarr root attributes."""
        ...

    def produce(self, k: int, slots: range) -> ChunkResult: ...


def _diff(old: Any, new: Any, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new)):
            out += _diff(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    return [] if old == new else [f"{prefix[:-1]}: {old!r} -> {new!r}"]


def prepare(out: Path, producer: Producer, chunk: int, compression=None) -> PairStore:
    """The store at ``out``, locked for this builder (release with ``unlock``):
    created if absent or empty, else opened and checked to be this very build
    (same spec); a store another builder holds, or anything else, is refused."""
    out = Path(out)
    spec = {**producer.spec(), "chunk": chunk, "n_slots": producer.n_slots}
    remove_stale_creations(out)
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        kwargs = {} if compression is None else {"compression": compression}
        try:
            return PairStore.create(
                out, producer.fields, producer.n_slots, chunk, spec, producer.attrs(), **kwargs
            )
        except _Raced:
            pass  # another builder created it meanwhile: open it like any other
    if not out.is_dir():
        raise StoreError(f"{out}: exists and is not a directory; refusing to overwrite it")
    store = PairStore.open(out)
    store.lock()
    differences = _diff(store.manifest["spec"], spec)
    if differences:
        store.unlock()
        changed = any(d.startswith("inputs.") for d in differences)
        raise StoreError(
            f"{out}: holds a different build; refusing to mix them ("
            + "; ".join(differences[:5])
            + (" ..." if len(differences) > 5 else "")
            + ")."
            + (" The input files changed since this build began." if changed else "")
            + " Use another --out."
        )
    return store


# Per-process state of pool workers (set once by the initializer).
_WORKER: dict[str, Any] = {}


def _init_worker(root: str, producer: Producer) -> None:
    _WORKER["store"] = PairStore.open(Path(root))
    _WORKER["producer"] = producer


def run_chunk(store: PairStore, producer: Producer, k: int) -> dict[str, Any]:
    """Produce and write chunk ``k``; returns the marker's summary."""
    t0 = time.perf_counter()
    result = producer.produce(k, store.slots(k))
    record = {
        "rejects": {r: int(n) for r, n in sorted(result.rejects.items())},
        "attempts": int(result.attempts),
        "seconds": round(time.perf_counter() - t0, 4),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    store.write_chunk(k, result.arrays, record)
    count = len(next(iter(result.arrays.values())))
    return {"chunk": k, "count": count, **record}


def _pool_chunk(k: int) -> dict[str, Any]:
    return run_chunk(_WORKER["store"], _WORKER["producer"], k)


def build(
    out: Path,
    producer: Producer,
    chunk: int = 512,
    workers: int = 1,
    progress: bool = True,
    compression=None,
    max_chunks: int | None = None,
) -> dict[str, Any]:
    """Build (or resume) the dataset at ``out``; returns the summary.

    ``workers`` > 1 runs whole chunks in that many processes; the Rust core
    parallelises inside each chunk anyway, so one worker is usually best on
    a small machine. ``max_chunks`` stops after that many new chunks (for
    benchmarks and tests); the store then stays resumable.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    t0 = time.perf_counter()
    store = prepare(out, producer, chunk, compression)
    try:
        return _build_locked(store, producer, workers, progress, max_chunks, t0)
    finally:
        store.unlock()


def _build_locked(
    store: PairStore,
    producer: Producer,
    workers: int,
    progress: bool,
    max_chunks: int | None,
    t0: float,
) -> dict[str, Any]:
    store.remove_stale()  # safe: no other builder writes here (we hold the lock)
    done = store.completed(verify=True)
    todo = [k for k in range(store.n_chunks) if k not in done]
    if max_chunks is not None:
        todo = todo[:max_chunks]
    bar = _Progress(store, done) if progress else None
    advance = bar.advance if bar is not None else (lambda summary: None)
    if workers == 1:
        for k in todo:
            advance(run_chunk(store, producer, k))
    else:
        ctx = multiprocessing.get_context("spawn")  # the parent may hold rayon threads
        with cf.ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=_init_worker, initargs=(str(store.root), producer)
        ) as pool:
            for fut in cf.as_completed([pool.submit(_pool_chunk, k) for k in todo]):
                advance(fut.result())
    if bar is not None:
        bar.close()
    from .finalize import finalize

    return finalize(store, time.perf_counter() - t0, resumed=len(done))


class _Progress:
    """A progress bar over pair slots, with the running reject count (none when piped)."""

    def __init__(self, store: PairStore, done: dict[int, dict]):
        from shadowmap.progress import progress_bar

        self.store = store
        self.rejects = sum(sum(m["rejects"].values()) for m in done.values())
        already = sum(len(store.slots(k)) for k in done)
        self.bar = progress_bar(total=store.n_slots, initial=already, unit="pair", desc="build")
        self.bar.set_postfix(rejects=self.rejects, refresh=False)

    def advance(self, summary: dict[str, Any]) -> None:
        self.rejects += sum(summary["rejects"].values())
        self.bar.set_postfix(rejects=self.rejects, refresh=False)
        self.bar.update(len(self.store.slots(summary["chunk"])))

    def close(self) -> None:
        self.bar.close()
