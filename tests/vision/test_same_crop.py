"""The teleop loop and a dataset build cut the same crop from the same depth frame."""

from __future__ import annotations

import io

import numpy as np

from shadowmap.data.synthetic import SyntheticHands
from shadowmap.dataset import PairStore, build
from shadowmap.dataset.pipeline import PipelineConfig, TeachNetPairs
from shadowmap.teleop import ConstantPredictor, LoopOptions, TeleopLoop, file_source
from tests.support.teleop import BallCollision, ListSink, colliding_pose, guard, limits


def test_teleop_and_the_dataset_build_cut_the_same_crop(tmp_path):
    root, out = tmp_path / "bighand", tmp_path / "d"
    SyntheticHands(seed=6, subjects=2, clutter=0.5).write(root, 8)
    build(out, TeachNetPairs(PipelineConfig("bighand", root=str(root))), chunk=4, progress=False)
    g = PairStore.open(out).group()
    valid = g["valid"][:]
    stored = dict(zip(g["source_index"][:][valid].tolist(), g["human"][:][valid], strict=True))
    assert len(stored) >= 4

    def run(**opt) -> dict[int, np.ndarray]:
        lim = limits()
        sink = ListSink()
        slow = {"crop": 30.0, "inference": 30.0, "filter": 30.0}  # no frame dropped when busy
        options = LoopOptions(display=False, deadlines=slow, **opt)
        pose = ConstantPredictor(lim.project(np.full(24, 0.2)))
        g = guard(lim, BallCollision(colliding_pose(lim)))
        TeleopLoop(file_source(root), pose, g, [sink], options, log=io.StringIO()).run()
        return {c.frame: c.crop for c in sink.cmds if c.crop is not None}

    # Tracking off: every frame is searched whole, as dataset builds search.
    crops = run(track_scale=0.0)
    assert set(stored) <= set(crops)
    for i, human in stored.items():
        np.testing.assert_array_equal(crops[i].astype(np.float16), human)
    # Tracking on: the first frame (no previous centre yet) is cut the same way.
    tracked = run()
    first = min(stored)
    assert first == 0
    np.testing.assert_array_equal(tracked[first].astype(np.float16), stored[first])
