"""How large is the head's joint-loss gradient into the estimator, beside the keypoint loss's?

    PYTHONPATH=python python studies/joint_grad.py --init bundled --data data/s256c \
        --batches 8 --batch-size 64 --seed 59

``train --joint-grad W`` adds ``W`` times the joint loss's gradient to the
estimator's own (keypoint) gradient (learning/keypose.py, ``Keypose._fed``).
This measures both at ``W = 1`` on augmented training batches of ``--data``,
the model of ``--init`` in training mode: the ratio of their norms over the
estimator's parameters (the ``W`` at which the two weigh the same is its
inverse) and their cosine (near 0: the joint loss asks the estimator for
something the keypoint loss does not). Results: docs/teachnet.md,
"The joint loss into the estimator".
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import torch

from shadowmap.learning.config import TrainConfig
from shadowmap.learning.data import joint_space_of, make_loader, open_split
from shadowmap.learning.runs import build_model, init_weights, stored_model


def flat_grad(loss: torch.Tensor, params: list[torch.nn.Parameter]) -> torch.Tensor:
    grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
    return torch.cat(
        [
            (g if g is not None else torch.zeros_like(p)).reshape(-1)
            for g, p in zip(grads, params, strict=True)
        ]
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--init", required=True, help="a keypose run, export or 'bundled'")
    ap.add_argument("--data", required=True)
    ap.add_argument("--batches", type=int, default=8)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--seed", type=int, default=59)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    data = open_split(args.data, "train", train=True)
    space = joint_space_of(data)
    # the model's settings as a run records them (missing keys: their defaults then)
    stored = TrainConfig.from_dict(
        {"data": args.data, "out": "", "variant": "keypose", "model": stored_model(args.init)},
        legacy=True,
    ).model
    model = build_model("keypose", replace(stored, joint_grad=1.0), space)
    init_weights(model, args.init, "keypose", space)
    model.train()
    params = [p for p in model.keypoints.parameters() if p.requires_grad]
    ratios, cosines = [], []
    order = torch.randperm(len(data)).tolist()  # a random draw of batches, fixed by --seed
    loader = make_loader(data, args.batch_size, sampler=order)
    for i, b in enumerate(loader):
        if i == args.batches:
            break
        terms = model.loss(model.run(model, b), b)
        g_kp = flat_grad(terms["keypoints"], params)
        g_j = flat_grad(terms["joints"], params)
        ratios.append(float(g_j.norm() / g_kp.norm()))
        cosines.append(float(torch.nn.functional.cosine_similarity(g_j, g_kp, dim=0)))
        print(f"batch {i}: |joint grad| / |keypoint grad| {ratios[-1]:.2f}, cos {cosines[-1]:.3f}")
    n = len(ratios)
    if n == 0:
        raise SystemExit(f"{args.data}: no training batch to measure")
    mean_r = sum(ratios) / n
    sd_r = math.sqrt(sum((r - mean_r) ** 2 for r in ratios) / max(n - 1, 1))
    mean_c = sum(cosines) / n
    print(
        f"{n} batches of {args.batch_size}: norm ratio {mean_r:.2f} (sd {sd_r:.2f}), "
        f"cosine {mean_c:.3f}; the two weigh the same at --joint-grad {1 / mean_r:.3f}"
    )


if __name__ == "__main__":
    main()
