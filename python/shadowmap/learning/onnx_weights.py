"""Weights back from an exported ONNX model, so that a model shipped without its
checkpoint (the bundled ``keypose.onnx``) can be fine-tuned (`train --init`).

The exporter keeps each parameter as an initializer, but under the names of the
module it traced, and aliased modules (Keypose's ``human`` chain shares the
estimator and head) make those names ambiguous. So the mapping is found by
probing rather than by name: the target model's parameters are set to
distinctive values, exported the same way, and each parameter is located among
the probe's initializers by value; the source file's initializer of that name
is its trained value. The result is checked by running both graphs on the same
crops, so a file of another architecture fails with a message, never loads
half-right.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import torch

from .export import check_outputs, export_onnx
from .family import Family
from .quantize import float_initializers

TOLERANCE = 1e-4  # rad, the export check's own


def _initializers(path: Path) -> dict[str, np.ndarray]:
    import onnx

    return float_initializers(onnx.load(str(path)))  # int8 weights dequantized


def _locate(probe: np.ndarray, found: dict[str, np.ndarray]) -> tuple[str, bool] | None:
    """The initializer holding ``probe``'s values (name, transposed) or None."""
    flat = probe.ravel()
    for name, a in found.items():
        if a.size != flat.size:
            continue
        if np.array_equal(a.ravel(), flat):
            return name, False
        if a.ndim == 2 and np.array_equal(a.T.ravel(), flat):  # Linear as MatMul
            return name, True
    return None


def load_onnx_weights(model: Family, path: str | Path, side: str = "human") -> None:
    """Fill ``model``'s ``side`` policy with the weights of the exported ``path``.

    ValueError naming the parameter or the difference when ``path`` was exported
    from another architecture; the model is then left as it was."""
    path = Path(path)
    policy = model.policy(side)
    training = policy.training
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    try:
        load_policy_weights(policy, path)
    except ValueError:  # the probe's values or half a load: put the model back as it was
        policy.load_state_dict(before)
        raise
    finally:  # exporting and checking run in eval mode; training resumes as it was
        policy.train(training)


def load_policy_weights(policy: torch.nn.Module, path: Path) -> float:
    """Fill the deployable ``policy`` from ``path``; the largest output difference
    left (rad). ValueError when it is over the tolerance."""
    params = dict(policy.named_parameters())  # unique tensors (aliases appear once)
    g = torch.Generator().manual_seed(12345)
    with torch.no_grad():
        for i, p in enumerate(params.values()):  # distinct ranges: no two can match
            p.copy_(torch.rand(p.shape, generator=g) + 2.0 * (i + 1))
    with tempfile.TemporaryDirectory() as d:
        probe = _initializers(export_onnx(policy.eval(), Path(d) / "probe.onnx"))
    source = _initializers(path)
    with torch.no_grad():
        for name, p in params.items():
            hit = _locate(p.detach().numpy(), probe)
            if hit is None:
                raise ValueError(f"{path}: cannot locate parameter {name} in the exported graph")
            init, transposed = hit
            a = source.get(init)
            if a is None or a.size != p.numel():
                raise ValueError(
                    f"{path}: parameter {name} ({tuple(p.shape)}) is missing or shaped "
                    f"differently (another architecture?)"
                )
            a = a.T if transposed else a
            p.copy_(torch.from_numpy(np.array(a, dtype=np.float32)).reshape(p.shape))
    diff = check_outputs(policy.eval(), path, None)["onnx"]
    if not diff <= TOLERANCE:
        raise ValueError(
            f"{path}: the weights loaded, but the model differs from the file by {diff:.3g} rad "
            f"(another architecture or options?)"
        )
    return diff
