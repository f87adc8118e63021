"""The network behind one small interface: crop in, 24 joints out.

``Predictor.predict(crop, center)`` takes a (H, W) float32 normalised crop
(``shadowmap.vision.normalize_depth``) and the crop's centre ((3,) mm,
camera frame; models that read it need it, the others ignore it) and
returns (24,) float64 joint angles in the canonical order. Adapters wrap a
torch module (a checkpoint's human branch, or an exported TorchScript file)
and an ONNX model
(onnxruntime); :func:`load_predictor` times the ones it can build and keeps
the faster.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shadowmap.spec import BUNDLED_MODEL


class Predictor(Protocol):
    name: str

    def predict(
        self, crop: NDArray[np.float32], center: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]: ...


class ConstantPredictor:
    """Always the same joints (tests, and a dry run without a network)."""

    def __init__(self, q: ArrayLike, name: str = "constant") -> None:
        self.q = np.array(q, dtype=np.float64)
        self.name = name

    def predict(
        self, crop: NDArray[np.float32], center: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        return self.q.copy()


class SequencePredictor:
    """Replays a (T, 24) sequence, one row per call, cycling (ground truth, adversarial outputs)."""

    def __init__(self, qs: ArrayLike, name: str = "sequence") -> None:
        self.qs = np.asarray(qs, dtype=np.float64)
        if self.qs.ndim != 2 or len(self.qs) == 0:
            raise ValueError(
                f"SequencePredictor: expected a (T, dof) array, got shape {self.qs.shape}"
            )
        self.name = name
        self.i = 0

    def predict(
        self, crop: NDArray[np.float32], center: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        q = self.qs[self.i % len(self.qs)].copy()
        self.i += 1
        return q


class FunctionPredictor:
    """Any ``crop -> joints`` callable."""

    def __init__(
        self, fn: Callable[[NDArray[np.float32]], ArrayLike], name: str = "function"
    ) -> None:
        self.fn, self.name = fn, name

    def predict(
        self, crop: NDArray[np.float32], center: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        return np.asarray(self.fn(crop), dtype=np.float64).reshape(-1)


class TorchPredictor:
    """A torch module mapping (N, 1, H, W) crops to (N, 24) joints (e.g. ``JointPolicy``)."""

    def __init__(self, module, name: str = "torch") -> None:
        import torch

        self.torch = torch
        self.module = module.eval() if hasattr(module, "eval") else module
        self.name = name
        self._x = None
        self.takes_center = bool(getattr(module, "takes_center", False))

    def predict(
        self, crop: NDArray[np.float32], center: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        torch = self.torch
        if self._x is None or self._x.shape[2:] != crop.shape:
            self._x = torch.empty((1, 1, *crop.shape), dtype=torch.float32)
        self._x[0, 0].copy_(torch.from_numpy(np.ascontiguousarray(crop, dtype=np.float32)))
        with torch.inference_mode():
            if self.takes_center:
                c = torch.as_tensor(_center(center), dtype=torch.float32).reshape(1, 3)
                y = self.module(self._x, c)
            else:
                y = self.module(self._x)
        return y.detach().numpy().astype(np.float64).reshape(-1)

    def predict_batch(
        self, crops: NDArray[np.float32], centers: NDArray[np.float32]
    ) -> NDArray[np.float64]:
        """(K, H, W) crops and (K, 3) centres -> (K, 24) joints, in one call."""
        torch = self.torch
        x = torch.from_numpy(np.ascontiguousarray(crops, dtype=np.float32)[:, None])
        with torch.inference_mode():
            if self.takes_center:
                y = self.module(x, torch.from_numpy(np.asarray(centers, np.float32)))
            else:
                y = self.module(x)
        return y.detach().numpy().astype(np.float64)


class OnnxPredictor:
    """An ONNX model (input (N, 1, H, W) float32, output (N, 24)) through onnxruntime."""

    def __init__(self, path: str | Path, threads: int | None = None, name: str = "onnx") -> None:
        try:
            import onnxruntime as ort
        except ImportError as e:
            raise RuntimeError(
                "ONNX models need onnxruntime: pip install 'shadowmap[teleop]'"
            ) from e
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        # idle pool threads must not spin: on 2 cores they starve capture and the sinks
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # noqa: BLE001 (onnxruntime's errors derive from Exception only)
            raise ValueError(f"not a loadable ONNX model: {path} (onnxruntime said: {e})") from e
        inputs = [i.name for i in self.session.get_inputs()]
        self.input = inputs[0]
        self.center_input = "center" if "center" in inputs else None
        self.takes_center = self.center_input is not None
        self.name = name
        self._x: NDArray[np.float32] | None = None
        self._c = np.zeros((1, 3), np.float32)

    def predict(
        self, crop: NDArray[np.float32], center: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        if self._x is None or self._x.shape[2:] != crop.shape:
            self._x = np.empty((1, 1, *crop.shape), dtype=np.float32)
        self._x[0, 0] = crop
        feed = {self.input: self._x}
        if self.center_input is not None:
            self._c[0] = _center(center)
            feed[self.center_input] = self._c
        y = self.session.run(None, feed)[0]
        return np.asarray(y, dtype=np.float64).reshape(-1)

    def predict_batch(
        self, crops: NDArray[np.float32], centers: NDArray[np.float32]
    ) -> NDArray[np.float64]:
        """(K, H, W) crops and (K, 3) centres -> (K, 24) joints, in one call."""
        feed = {self.input: np.ascontiguousarray(crops, dtype=np.float32)[:, None]}
        if self.center_input is not None:
            feed[self.center_input] = np.ascontiguousarray(centers, dtype=np.float32)
        y = self.session.run(None, feed)[0]
        return np.asarray(y, dtype=np.float64)


class RollAveraged:
    """A model's joints averaged over camera rolls of each crop.

    A roll about the optical axis moves the hand rigidly (its joints stay
    as they were), so the copies' predictions are of the same pose; their
    mean is steadier than one. One batched call of K crops: ``3,-3`` took
    4.0 ms against 1.6 for a single crop on 2 threads (docs/teachnet.md,
    "Rolled copies").
    ``inner`` needs ``predict_batch`` and must read the crop's centre.
    """

    def __init__(self, inner, angles_deg: Sequence[float]) -> None:
        self.angles = np.asarray(list(angles_deg), np.float64)
        if self.angles.size == 0 or not np.all(np.isfinite(self.angles)):
            raise ValueError(f"rolls: expected finite angles in degrees, got {angles_deg!r}")
        if not hasattr(inner, "predict_batch") or not getattr(inner, "takes_center", False):
            raise ValueError(
                f"rolls need a model that reads the crop's centre; {inner.name} does not"
            )
        self.inner = inner
        self.takes_center = True
        self.name = f"{inner.name}, rolls {','.join(f'{a:g}' for a in self.angles)}"

    def predict(
        self, crop: NDArray[np.float32], center: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        from shadowmap.vision.augment import rolled_copies

        crops, centers = rolled_copies(crop, _center(center), self.angles)
        return self.inner.predict_batch(crops, centers).mean(axis=0)


def _center(center: ArrayLike | None) -> NDArray[np.float64]:
    c = None if center is None else np.asarray(center, dtype=np.float64).reshape(-1)
    if c is None or c.shape != (3,) or not np.all(np.isfinite(c)) or not c[2] > 0:
        raise ValueError(
            "this model reads the crop's centre: pass predict(crop, center) with a finite "
            f"(3,) centre in mm, z > 0 (got {center!r})"
        )
    return c


def time_predictor(p: Predictor, size: int = 100, warmup: int = 5, n: int = 30) -> float:
    """Median seconds per call on a random crop."""
    crop = np.random.default_rng(0).uniform(-1, 1, (size, size)).astype(np.float32)
    center = np.array([60.0, -40.0, 550.0])
    for _ in range(warmup):
        p.predict(crop, center)
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        p.predict(crop, center)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def fastest(candidates: Sequence[Predictor], size: int = 100) -> tuple[Predictor, dict[str, float]]:
    """The candidate with the smallest median latency, and every candidate's time (s)."""
    if not candidates:
        raise ValueError("no predictor to choose from")
    times = {p.name: time_predictor(p, size) for p in candidates}
    best = min(candidates, key=lambda p: times[p.name])
    return best, times


def bundled_model() -> Path:
    """The bundled default model; FileNotFoundError naming it if this install lacks it."""
    if not BUNDLED_MODEL.is_file():
        raise FileNotFoundError(
            f"no bundled model at {BUNDLED_MODEL}; pass --model (an .onnx, export or run)"
        )
    return BUNDLED_MODEL


def load_predictor(
    spec: str | Path, backend: str = "auto", rolls: Sequence[float] | None = None
) -> tuple[Predictor, dict[str, float]]:
    """A predictor from a path, and the timings that chose it.

    ``spec``: an ``.onnx`` file; a TorchScript file (``shadowmap export``'s
    ``policy.pt``); an export folder holding either; or a training run
    (folder or checkpoint) whose human branch is used directly and also
    exported to ONNX for comparison. ``backend``: auto | torch | onnx.
    ``rolls`` (degrees): the chosen predictor averaged over those camera
    rolls of each crop (:class:`RollAveraged`), timed as such.
    """
    if backend not in ("auto", "torch", "onnx"):
        raise ValueError(f"backend must be auto, torch or onnx, got {backend!r}")
    path = Path(spec)
    if not path.exists():
        raise FileNotFoundError(f"no model at {path}")
    cands: list[Predictor] = []
    want_torch, want_onnx = backend in ("auto", "torch"), backend in ("auto", "onnx")
    if path.is_file() and path.suffix == ".onnx":
        cands += _onnx_variants(path)
    elif path.is_dir() and ((path / "policy.onnx").is_file() or (path / "policy.pt").is_file()):
        if want_onnx and (path / "policy.onnx").is_file():
            cands += _onnx_variants(path / "policy.onnx")
        # auto without torch (shadowmap[teleop] alone): the folder's ONNX model
        if (
            want_torch
            and (path / "policy.pt").is_file()
            and (backend == "torch" or _has_torch() or not (path / "policy.onnx").is_file())
        ):
            cands.append(_torchscript(path / "policy.pt"))
    else:
        try:
            ts = _torchscript(path) if path.is_file() else None
        except ValueError:
            ts = None  # a training checkpoint, or neither (load_run says which)
        if ts is not None:
            cands.append(ts)
        else:
            if path.is_dir() and not any((path / n).is_file() for n in ("best.pt", "last.pt")):
                raise FileNotFoundError(
                    f"{path}: neither an export folder (policy.onnx, policy.pt) "
                    "nor a training run (best.pt, last.pt)"
                )
            policy = _run_policy(path)
            if want_torch:
                cands.append(TorchPredictor(policy, name="torch"))
            if want_onnx:
                cands += _onnx_variants(_onnx_of(policy))
    if not cands:
        raise ValueError(f"{path}: no {backend} model found")
    if rolls:
        cands = [RollAveraged(c, rolls) for c in cands]
    return fastest(cands)


def _has_torch() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def _torchscript(path: Path) -> TorchPredictor:
    """TorchScript, loaded by torch (RuntimeError naming the extra without it)."""
    import warnings

    try:
        import torch
    except ImportError as e:
        raise RuntimeError(
            f"{path}: TorchScript models need torch: pip install 'shadowmap[train]' "
            "(or use the .onnx export, which needs only shadowmap[teleop])"
        ) from e
    try:
        with warnings.catch_warnings():  # TorchScript is deprecated in torch 2.x, still supported
            warnings.simplefilter("ignore", FutureWarning)
            module = torch.jit.load(str(path), map_location="cpu")
    except Exception as e:  # noqa: BLE001 (torch raises RuntimeError, ValueError, pickle errors)
        said = str(e).split(". ")[0]  # its first sentence; the rest is boilerplate
        raise ValueError(f"not TorchScript: {path} (torch.jit.load said: {said})") from e
    p = TorchPredictor(module, name="torchscript")
    p.takes_center = len(list(module.graph.inputs())) > 2  # self, crop (and the centre)
    return p


def _run_policy(path: Path):
    try:
        from shadowmap.learning.runs import load_run
    except ImportError as e:
        raise RuntimeError(
            f"{path}: loading a training run needs torch ({e}): pip install 'shadowmap[train]', "
            "or export the run (`shadowmap export`) and pass its .onnx"
        ) from e
    run = load_run(path)
    return run.model.policy("human").eval()


def _onnx_variants(path: Path) -> list[OnnxPredictor]:
    """One thread and onnxruntime's default: small models often run best on one."""
    return [OnnxPredictor(path, threads=1, name="onnx-1thread"), OnnxPredictor(path, name="onnx")]


def _onnx_of(policy) -> Path:
    from shadowmap.learning.export import export_onnx

    out = Path(tempfile.mkdtemp(prefix="shadowmap-teleop-")) / "policy.onnx"
    export_onnx(policy, out)
    return out
