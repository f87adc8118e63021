"""A stand-in chunk producer for the dataset tests (never shipped).

It has the real pipeline's fields (`dataset.schema`) and reject bookkeeping but makes its
images and joints from a seeded generator, so store, resume, determinism,
splits and the Dataset are tested without the retargeter and renderer.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from shadowmap.dataset.build import ChunkResult
from shadowmap.dataset.schema import pair_fields

VIEWS = 9  # the dataset's robot views


def _blob(rng: np.random.Generator, size: int) -> np.ndarray:
    img = np.ones((size, size), np.float32)
    c = rng.integers(size // 4, 3 * size // 4, 2)
    cv2.circle(
        img,
        (int(c[0]), int(c[1])),
        int(rng.integers(3, size // 4)),
        float(rng.uniform(-0.9, 0.5)),
        -1,
    )
    return img


class StandIn:
    """``finite``: BigHand-like (slots are frames, rejects leave holes);
    otherwise synthetic-like (rejects are replaced, every slot filled)."""

    def __init__(
        self,
        n: int,
        seed: int = 0,
        subjects: int = 10,
        delay: float = 0.0,
        finite: bool = False,
        size: int = 32,
        split: str | None = None,
        motion: str | None = None,
    ):
        self.n_slots, self.seed, self.subjects, self.delay, self.finite = (
            n,
            seed,
            subjects,
            delay,
            finite,
        )
        self.size, self.split, self.motion = size, split, motion
        self.fields = pair_fields(size, VIEWS)

    def spec(self):
        spec = {
            "source": "standin",
            "n": self.n_slots,
            "seed": self.seed,
            "subjects": self.subjects,
            "finite": self.finite,
            "size": self.size,
        }
        return spec if self.split is None else {**spec, "split": self.split}

    def attrs(self):
        return {
            "seed": self.seed,
            "joint_names": [f"J{i}" for i in range(24)],
            "lower": [-1.0] * 24,
            "upper": [1.0] * 24,
            **({} if self.motion is None else {"motion": self.motion}),
        }

    def produce(self, k: int, slots: range) -> ChunkResult:
        rng = np.random.default_rng([self.seed, k])
        extra = np.random.default_rng([self.seed, k, 1])  # its own stream: rng's stays as it was
        time.sleep(self.delay)
        out: dict[str, list] = {f.name: [] for f in self.fields}
        rejects = {"not_collision_free": 0, "empty_human_crop": 0}
        attempts = 0
        while len(out["valid"]) < len(slots) and not (self.finite and attempts == len(slots)):
            attempts += 1
            u = rng.uniform()
            human = _blob(rng, self.size)
            if u < 0.1:
                rejects["not_collision_free"] += 1
                continue
            if u < 0.15:
                rejects["empty_human_crop"] += 1
                continue
            out["human"].append(human)
            out["robot"].append(np.stack([_blob(rng, self.size) for _ in range(VIEWS)]))
            out["joints"].append(rng.uniform(-1, 1, 24))
            out["human_keypoints"].append(rng.normal(0, 50, (21, 3)) + [0, 0, 500])
            out["human_center"].append([0.0, 0.0, 500.0])
            out["robot_keypoints"].append(rng.normal(0, 0.05, (20, 3)))
            out["subject"].append(rng.integers(self.subjects))
            out["source_index"].append(
                slots.start + attempts - 1 if self.finite else k * 10**6 + attempts - 1
            )
            out["valid"].append(True)
            out["residual"].append(rng.exponential(2.0))
            out["iterations"].append(extra.integers(1, 40))
            out["converged"].append(True)
            out["min_distance"].append(extra.uniform(0.001, 0.02))
        arrays = {
            f.name: np.asarray(out[f.name], dtype=f.dtype).reshape(-1, *f.shape)
            for f in self.fields
        }
        return ChunkResult(arrays, rejects, attempts)
