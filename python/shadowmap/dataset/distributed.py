"""The same build on a Dask distributed cluster.

Each task builds one whole chunk and writes it straight into the store (a
filesystem every worker sees), exactly as a local worker does: same chunk
function, same markers, so determinism and resume are the build's own.
Why Dask rather than Ray: see docs/dataset.md (pure-Python install already
in our requirements, a LocalCluster of processes for tests, tasks of plain
functions, no object store needed since workers write their own output).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from .build import Producer, _Progress, prepare, run_chunk
from .store import PairStore

# Per-worker-process cache: the producer's heavy state is built once per
# process, not once per task.
_CACHE: dict[tuple[str, str], tuple[PairStore, Producer]] = {}


def _task(root: str, token: str, producer: Producer, k: int) -> dict[str, Any]:
    key = (root, token)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = (PairStore.open(Path(root)), producer)
    store, cached = _CACHE[key]
    return run_chunk(store, cached, k)


def build_distributed(
    out: Path,
    producer: Producer,
    client,
    chunk: int = 512,
    progress: bool = True,
    compression=None,
) -> dict[str, Any]:
    """Build (or resume) ``out`` with the workers of the Dask ``client``.

    A task lost with its worker is rerun by Dask (its chunk is rewritten from
    scratch); a build stopped altogether resumes like a local one.
    """
    t0 = time.perf_counter()
    store = prepare(out, producer, chunk, compression)
    try:
        return _build_locked(store, producer, client, progress, t0)
    finally:
        store.unlock()


def _build_locked(
    store: PairStore, producer: Producer, client, progress: bool, t0: float
) -> dict[str, Any]:
    from dask.base import tokenize
    from distributed import as_completed

    store.remove_stale()  # safe: no other builder writes here (we hold the lock)
    done = store.completed(verify=True)
    todo = [k for k in range(store.n_chunks) if k not in done]
    token = tokenize(store.manifest["spec"])
    root = str(store.root.resolve())
    remote = client.scatter(producer, broadcast=True)
    futures = [
        client.submit(_task, root, token, remote, k, key=f"shadowmap-chunk-{token}-{k}", pure=False)
        for k in todo
    ]
    bar = _Progress(store, done) if progress else None
    try:
        for fut in as_completed(futures):
            summary = fut.result()
            if bar is not None:
                bar.advance(summary)
    finally:
        if bar is not None:
            bar.close()
    from .finalize import finalize

    return finalize(store, time.perf_counter() - t0, resumed=len(done))
