"""What training reads: several dataset folders joined as one (`--data A,B`)."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from shadowmap.dataset import build
from shadowmap.learning.data import Joined, check_data, joint_space_of, make_loader, open_split
from shadowmap.learning.fake import FakePairs, shadow_space
from shadowmap.learning.train import TrainConfig, train
from tests.support.standin import StandIn


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("joined")
    out = []
    for k, n in enumerate((300, 200)):
        d = root / f"d{k}"
        build(d, StandIn(n, seed=5 + k, subjects=6, size=100), chunk=128, progress=False)
        out.append(str(d))
    return out


def test_a_joined_split_holds_every_part_in_the_order_asked(folders):
    a, b = (open_split(f, "val", train=False) for f in folders)
    joined = open_split(",".join(folders), "val", train=False)
    assert isinstance(joined, Joined) and joined.batched
    assert len(joined) == len(a) + len(b) and len(a) and len(b)
    ask = [len(a), 0, len(a) + len(b) - 1, 1]  # b, a, b, a: parts interleaved
    got = joined[ask]
    want = [b[0], a[0], b[len(b) - 1], a[1]]
    for key in ("human", "joints", "human_center", "index"):
        assert torch.equal(got[key], torch.stack([w[key] for w in want])), key
    assert torch.equal(joined[len(a)]["joints"], b[0]["joints"])
    assert joined.joint_space == joint_space_of(a)
    seen = sum(len(x["joints"]) for x in make_loader(joined, 64))
    assert seen == len(joined)
    with pytest.raises(IndexError, match="out of range"):
        joined[len(joined)]


def test_bad_joins_name_what_is_wrong(folders, tmp_path):
    with pytest.raises(ValueError, match="named twice"):
        check_data(f"{folders[0]},{folders[0]}")
    with pytest.raises(ValueError, match="empty name"):
        check_data(f"{folders[0]},")
    with pytest.raises(FileNotFoundError, match="nope"):
        check_data(f"{folders[0]},{tmp_path / 'nope'}")
    space = shadow_space()
    other = dataclasses.replace(space, active=space.active[:-1])
    with pytest.raises(ValueError, match="fake-b maps other joints than fake-a"):
        Joined([FakePairs(8, space=space), FakePairs(8, space=other)], ["fake-a", "fake-b"])


def test_a_run_trains_on_joined_sets(tmp_path, tiny):
    run = tmp_path / "run"
    cfg = TrainConfig.of(
        data="fake:64,fake:32", out=str(run), model=tiny, epochs=1, batch_size=16, threads=1
    )
    train(cfg)
    assert json.loads((run / "config.json").read_text())["data"] == "fake:64,fake:32"
    assert json.loads((run / "done.json").read_text())["reason"] == "all epochs done"
