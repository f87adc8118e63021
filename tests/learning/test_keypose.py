"""Keypose: dense keypoint voting, the palm-frame joint head, training and export."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from shadowmap.learning.choices import JOINT_LOSSES
from shadowmap.learning.evaluate import predict
from shadowmap.learning.export import export_run
from shadowmap.learning.fake import FakePairs
from shadowmap.learning.joint_head import BONES, JointHead, bone_directions, palm_frame
from shadowmap.learning.keypose import (
    JOINT_LOSS,
    GroupNorm,
    Keypose,
    mean_worst_joint_l1,
    worst_joint_l1,
)
from shadowmap.learning.runs import load_run
from shadowmap.learning.train import TrainConfig, train
from tests.support.learning import toy_space


def random_rotation(rng: np.random.Generator) -> torch.Tensor:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return torch.tensor(q, dtype=torch.float32)


def test_palm_frame_ignores_where_the_hand_is():
    rng = np.random.default_rng(0)
    kp = torch.tensor(rng.normal(0, 1, (4, 21, 3)), dtype=torch.float32)
    r, t = random_rotation(rng), torch.tensor([0.3, -0.2, 1.5])
    moved = kp @ r.T + t
    np.testing.assert_allclose(palm_frame(moved), palm_frame(kp), atol=1e-5)
    p = palm_frame(kp)
    assert torch.allclose(p[:, 0], torch.zeros(4, 3), atol=1e-6)  # wrist at the origin
    mcp = p[:, [2, 3, 4]].mean(1)  # IMCP, MMCP, RMCP: their mean lies on +z
    assert torch.allclose(mcp[:, :2], torch.zeros(4, 2), atol=1e-5) and (mcp[:, 2] > 0).all()


def test_bone_directions_are_unit_and_blind_to_the_hands_size():
    rng = np.random.default_rng(1)
    kp = torch.tensor(rng.normal(0, 1, (3, 21, 3)), dtype=torch.float32)
    p = palm_frame(kp)
    d = bone_directions(p).reshape(3, len(BONES), 3)
    assert len(BONES) == 20 and len({b for _, b in BONES}) == 20  # every point but the wrist
    np.testing.assert_allclose(torch.linalg.vector_norm(d, dim=-1), 1.0, atol=1e-5)
    wrist, imcp = BONES[0]
    expected = (p[:, imcp] - p[:, wrist]) / torch.linalg.vector_norm(
        p[:, imcp] - p[:, wrist], dim=-1, keepdim=True
    )
    np.testing.assert_allclose(d[:, 0], expected, atol=1e-6)
    np.testing.assert_allclose(bone_directions(2.5 * p), bone_directions(p), atol=1e-5)
    head = JointHead(toy_space(), hidden=16, bones=True)
    assert head._inputs(kp).shape == (3, 63 + 60)
    assert JointHead(toy_space(), hidden=16)._inputs(kp).shape == (3, 63)


@pytest.mark.parametrize("members, context", [(1, 0), (1, 8), (3, 8)])
def test_a_bones_head_starts_as_the_head_it_widens(members, context):
    torch.manual_seed(0)
    plain = JointHead(toy_space(), hidden=16, context=context, members=members)
    wide = JointHead(toy_space(), hidden=16, context=context, members=members, bones=True)
    wide.load_without_bones(plain)
    plain.eval(), wide.eval()  # no dropout
    kp, spread, ctx = torch.randn(5, 21, 3), torch.rand(5, 21, 3), torch.randn(5, 21, 8)
    extra = (spread, ctx) if context else ()
    assert torch.allclose(wide(kp, *extra), plain(kp, *extra), atol=1e-6)
    w = wide.mlp[0].weight
    assert w.shape[1] == plain.mlp[0].weight.shape[1] + 60 and w[:, 63:123].abs().sum() == 0
    with pytest.raises(ValueError, match="from a head without bones"):
        plain.load_without_bones(wide)


def test_the_mean_worst_loss_takes_the_worst_joint_of_the_ensembles_mean():
    target = torch.zeros(2, 3)
    # two members whose errors cancel in the mean on joint 0, add up on joint 2
    pred = torch.tensor([[[0.4, 0.0, 0.1], [0.0, 0.2, 0.0]], [[-0.4, 0.0, 0.1], [0.0, 0.2, 0.0]]])
    t = target.expand_as(pred)
    l1 = pred.abs().mean()
    # mean output: [[0, 0, 0.1], [0, 0.2, 0]] -> worst joints 0.1 and 0.2
    assert torch.isclose(mean_worst_joint_l1(pred, t, weight=1.0), l1 + 0.15)
    # each member's own worst joints: 0.4, 0.2, 0.4, 0.2
    assert torch.isclose(worst_joint_l1(pred, t, weight=1.0), l1 + 0.3)
    one = pred[0]  # one member: the plain worst-joint loss
    assert torch.equal(mean_worst_joint_l1(one, target), worst_joint_l1(one, target))
    assert JOINT_LOSS["l1-worst-mean"] is mean_worst_joint_l1


def test_group_norm_is_torchs_in_every_memory_layout():
    torch.manual_seed(0)
    gn, ref = GroupNorm(4, 16), torch.nn.GroupNorm(4, 16)
    with torch.no_grad():
        gn.weight.uniform_(0.5, 2), gn.bias.uniform_(-1, 1)
    ref.load_state_dict(gn.state_dict())  # the same parameters: old checkpoints load
    x = torch.randn(3, 16, 9, 7)
    xl = x.contiguous(memory_format=torch.channels_last).requires_grad_()
    y = gn(xl)
    assert y.is_contiguous(memory_format=torch.channels_last)  # the next conv's layout
    torch.testing.assert_close(y, ref(x), rtol=1e-5, atol=1e-5)
    y.square().sum().backward()
    xr = x.clone().requires_grad_()
    ref(xr).square().sum().backward()
    torch.testing.assert_close(xl.grad, xr.grad, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(gn(x), ref(x), rtol=1e-5, atol=1e-5)  # NCHW unchanged


def test_policy_outputs_joints_in_limits_and_keypoints_in_crop_units():
    sp = toy_space()
    m = Keypose(sp).eval()
    x = torch.rand(3, 1, 100, 100) * 2 - 1
    with torch.no_grad():
        out = m(x)
        q = m.policy()(x)
    assert out["keypoints"].shape == (3, 21, 3) and out["q_human"].shape == (3, sp.n_active)
    assert q.shape == (3, 24)
    lo, hi = np.asarray(sp.lower), np.asarray(sp.upper)
    assert np.all((q.numpy() >= lo - 1e-6) & (q.numpy() <= hi + 1e-6))
    # votes are weighted means of positions inside the crop (+ bounded-ish offsets)
    assert out["keypoints"].abs().max() < 10


def test_the_context_head_reads_each_keypoints_spread_and_features():
    sp = toy_space()
    m = Keypose(sp).eval()
    x = torch.rand(3, 1, 100, 100) * 2 - 1
    with torch.no_grad():
        kp, spread, context = m.keypoints.features(x)
        assert torch.equal(kp, m.keypoints(x))
        assert spread.shape == (3, 21, 3) and (spread >= 0).all()
        assert context.shape == (3, 21, 64)
        q = m.head(kp, spread, context)
        # the features matter: other features, other joints
        assert not torch.allclose(q, m.head(kp, spread, context + 1.0))
        assert torch.allclose(m.policy()(x)[:, sp.active], q, atol=1e-6)
    with pytest.raises(ValueError, match="spread and context"):
        m.head(kp)
    plain = Keypose(sp, context=False).eval()
    assert not plain.head.context and plain.policy()(x).shape == (3, 24)


def test_the_joint_loss_trains_the_head_only():
    ds = FakePairs(8)
    b = {k: torch.stack([ds[i][k] for i in range(8)]) for k in Keypose.input_keys}
    m = Keypose(ds.joint_space)
    m.loss(m(b["human"]), b)["joints"].backward()
    assert all(p.grad is None for p in m.keypoints.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.head.parameters())


@pytest.mark.parametrize("members", [1, 3])
def test_joint_grad_sends_the_joint_loss_into_the_estimator_scaled(members):
    ds = FakePairs(8)
    b = {k: torch.stack([ds[i][k] for i in range(8)]) for k in Keypose.input_keys}
    grads = {}
    for scale in (1.0, 0.25):
        torch.manual_seed(0)
        m = Keypose(ds.joint_space, members=members, joint_grad=scale)
        out = m(b["human"])
        m.loss(out, b)["joints"].backward()
        grads[scale] = torch.cat([p.grad.flatten() for p in m.keypoints.parameters()])
    assert grads[1.0].abs().sum() > 0
    assert torch.allclose(grads[0.25], 0.25 * grads[1.0], rtol=1e-4, atol=1e-9)
    torch.manual_seed(0)
    plain = Keypose(ds.joint_space, members=members)  # the same weights, detached
    assert torch.equal(plain(b["human"])["q_human"], out["q_human"])  # values unchanged


def test_joint_grad_is_refused_when_it_could_do_nothing_or_harm():
    sp = FakePairs(1).joint_space
    for bad in (-0.5, float("nan")):
        with pytest.raises(ValueError, match="joint_grad"):
            Keypose(sp, joint_grad=bad)
        with pytest.raises(ValueError, match="joint_grad"):
            TrainConfig.of(data="fake:8", out="x", variant="keypose", joint_grad=bad).validate()
    with pytest.raises(ValueError, match="nothing for it to move"):
        Keypose(sp, joint_grad=1.0).freeze("keypoints")
    for other in (dict(variant="hard-late"), dict(variant="keypose", freeze="keypoints")):
        with pytest.raises(ValueError, match="--joint-grad"):
            TrainConfig.of(data="fake:8", out="x", joint_grad=1.0, **other).validate()


def test_the_joint_loss_is_the_one_configured(tmp_path):
    ds = FakePairs(8)
    b = {k: torch.stack([ds[i][k] for i in range(8)]) for k in Keypose.input_keys}
    target = ds.joint_space.select(b["joints"]).float()
    F = torch.nn.functional
    for name, loss in (
        ("mse", F.mse_loss),
        ("l1", F.l1_loss),
        ("huber", lambda q, t: F.smooth_l1_loss(q, t, beta=0.05)),
        ("l1-worst", lambda q, t: F.l1_loss(q, t) + 0.25 * (q - t).abs().amax(-1).mean()),
    ):
        torch.manual_seed(0)
        m = Keypose(ds.joint_space, joint_loss=name)
        out = m.run(m, b)
        got = m.loss(out, b)["joints"]
        assert torch.allclose(got, loss(out["q_human"], target))
    # huber: half the squared error within 0.05 rad, the absolute error less 0.025 beyond
    q = torch.tensor([0.0, 0.0]), torch.tensor([0.02, 0.3])
    assert torch.allclose(
        Keypose(ds.joint_space, joint_loss="huber").joint_loss(*q),
        torch.tensor((0.5 * 0.02**2 / 0.05 + (0.3 - 0.025)) / 2),
    )
    # l1-worst: the mean error plus each frame's largest one, averaged over frames
    q = torch.tensor([[0.0, 0.0], [0.0, 0.0]]), torch.tensor([[0.1, -0.3], [0.2, 0.0]])
    want = 0.6 / 4 + 0.25 * (0.3 + 0.2) / 2  # WORST_WEIGHT 0.25
    assert torch.allclose(JOINT_LOSS["l1-worst"](*q), torch.tensor(want))
    assert torch.allclose(worst_joint_l1(*q, weight=0.0), F.l1_loss(*q))
    pred = torch.zeros(2, 2, requires_grad=True)  # the worst joint of a frame gets the extra pull
    worst_joint_l1(pred, q[1], weight=1.0).backward()
    assert torch.allclose(pred.grad, torch.tensor([[-0.25, 0.75], [-0.75, 0.0]]))
    assert set(JOINT_LOSS) == set(JOINT_LOSSES)  # what the CLI offers is what trains
    with pytest.raises(ValueError, match="joint_loss must be one of"):
        Keypose(ds.joint_space, joint_loss="cauchy")
    with pytest.raises(ValueError, match="only keypose has the choice"):
        TrainConfig.of(data="d", out="o", variant="hard-late", joint_loss="l1").validate()
    run = tmp_path / "l1"
    cfg = TrainConfig.of(
        data="fake:64", out=str(run), variant="keypose", epochs=1, batch_size=16, threads=1,
        joint_loss="l1", max_train_batches=2,
    )  # fmt: skip
    train(cfg)
    loaded = load_run(run)  # the run records its loss and rebuilds with it
    assert loaded.model.joint_loss is torch.nn.functional.l1_loss


@pytest.fixture(scope="module")
def keypose_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("kp") / "run"
    cfg = TrainConfig.of(
        data="fake:160", out=str(out), variant="keypose", epochs=3, batch_size=16, threads=1
    )
    train(cfg)
    return out


def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters(), strict=True))


def head_on(keypose_run, out, **head):
    """A head trained on ``keypose_run``'s frozen estimator (one cached pass), loaded."""
    cfg = TrainConfig.of(
        data="fake:160", out=str(out), variant="keypose", epochs=1, batch_size=16,
        threads=1, init=str(keypose_run), freeze="keypoints", cache_passes=1, **head,
    )  # fmt: skip
    train(cfg)
    return load_run(out, "last.pt")


def test_training_lowers_both_losses_and_the_run_loads(keypose_run):
    from shadowmap.learning.runs import LOG_FILE, read_log

    rows = read_log(keypose_run / LOG_FILE)
    assert len(rows) == 3
    first, last = rows[0], rows[-1]
    assert float(last["train_keypoints"]) < float(first["train_keypoints"])
    assert float(last["train_joints"]) < float(first["train_joints"])
    run = load_run(keypose_run)
    assert run.variant == "keypose" and isinstance(run.model, Keypose)
    p = predict(run, FakePairs(40, seed=2, space=run.space))
    assert p.q_pred.shape == (40, 24) and np.isfinite(p.q_pred).all()


def test_export_matches_pytorch(keypose_run, tmp_path):
    meta = export_run(load_run(keypose_run), tmp_path / "export")
    assert meta["variant"] == "keypose"
    assert (tmp_path / "export" / "policy.onnx").is_file()
    assert max(meta["max_abs_diff"].values()) < 1e-4


def test_init_starts_a_run_from_another_runs_weights(keypose_run, tmp_path):
    from shadowmap.learning.runs import init_weights

    src = load_run(keypose_run)
    cfg = TrainConfig.of(
        data="fake:160", out=str(tmp_path / "ft"), variant="keypose", epochs=1, batch_size=16,
        threads=1, init=str(keypose_run), max_train_batches=1,
    )  # fmt: skip
    train(cfg)
    tuned = load_run(tmp_path / "ft", "last.pt")
    moved = [(a - b).abs().max() for a, b in zip(
        tuned.model.parameters(), src.model.parameters(), strict=True
    )]  # fmt: skip
    assert max(moved) < 0.05  # one small step from the source, not a fresh init
    other = Keypose(src.space, width=16)
    with pytest.raises(ValueError, match="different architecture"):
        init_weights(other, keypose_run, "keypose", src.space)
    with pytest.raises(ValueError, match="a keypose run, not hard-late"):
        init_weights(other, keypose_run, "hard-late", src.space)


def test_init_from_an_exported_model_recovers_its_weights(keypose_run, tmp_path):
    from shadowmap.learning.onnx_weights import load_onnx_weights
    from shadowmap.learning.runs import init_weights

    src = load_run(keypose_run)
    export_run(src, tmp_path / "export", torchscript=False)
    onnx = tmp_path / "export" / "policy.onnx"
    torch.manual_seed(7)  # a fresh model with other weights
    fresh = Keypose(src.space)
    init_weights(fresh, onnx, "keypose", src.space)
    trained = src.model.state_dict().values()
    for (name, a), b in zip(fresh.state_dict().items(), trained, strict=True):
        assert torch.equal(a, b), name  # every parameter, exactly
    with pytest.raises(ValueError, match="a keypose model, not hard-late"):
        init_weights(fresh, onnx, "hard-late", src.space)
    other = Keypose(src.space, width=16)
    before = [p.clone() for p in other.parameters()]
    with pytest.raises(ValueError, match="missing or shaped differently"):
        load_onnx_weights(other, onnx)
    assert all(torch.equal(a, b) for a, b in zip(other.parameters(), before, strict=True))
    with pytest.raises(ValueError, match="another architecture"):
        load_onnx_weights(Keypose(src.space, upright=False), onnx)
    # the same parameters in a graph that computes something else (other limits)
    import onnx as onnx_lib
    from onnx import numpy_helper

    m = onnx_lib.load(str(onnx))
    for c in m.graph.initializer:  # the folded constants (parameters are named branch.*)
        if not c.name.startswith("branch.") and c.data_type == onnx_lib.TensorProto.FLOAT:
            c.CopyFrom(numpy_helper.from_array(numpy_helper.to_array(c) * 1.5, c.name))
    onnx_lib.save(m, str(tmp_path / "other.onnx"))
    with pytest.raises(ValueError, match="differs from the file by"):
        load_onnx_weights(Keypose(src.space), tmp_path / "other.onnx")


def test_freezing_the_estimator_trains_a_new_head_on_it(tmp_path):
    from shadowmap.learning.runs import init_weights

    plain = tmp_path / "plain"
    cfg = TrainConfig.of(
        data="fake:160", out=str(plain), variant="keypose", epochs=1, batch_size=16,
        threads=1, head_context=False, max_train_batches=2,
    )  # fmt: skip
    train(cfg)
    src = load_run(plain)
    assert not src.model.head.context
    fresh = Keypose(src.space)  # a context head: not the source's
    with pytest.raises(ValueError, match="different architecture"):
        init_weights(fresh, plain, "keypose", src.space)
    cfg = TrainConfig.of(
        data="fake:160", out=str(tmp_path / "head"), variant="keypose", epochs=1,
        batch_size=16, threads=1, init=str(plain), freeze="keypoints", max_train_batches=2,
    )  # fmt: skip
    train(cfg)
    tuned = load_run(tmp_path / "head", "last.pt")
    assert tuned.model.head.context
    for (name, a), b in zip(
        tuned.model.keypoints.state_dict().items(),
        src.model.keypoints.state_dict().values(),
        strict=True,
    ):
        assert torch.equal(a, b), name  # the estimator is the source's, untouched
    torch.manual_seed(0)  # the head: two steps from its own fresh init, not a probe's values
    moved = [
        float((a - b).abs().max())
        for a, b in zip(
            tuned.model.head.parameters(), Keypose(src.space).head.parameters(), strict=True
        )
    ]
    assert 0 < max(moved) < 0.5


def test_cached_estimator_outputs_train_the_head(keypose_run, tmp_path):
    src = load_run(keypose_run)
    m = Keypose(src.space)
    with pytest.raises(ValueError, match="only when it is frozen"):
        m.cache(FakePairs(8, space=src.space), 1)
    m.load_state_dict(src.model.state_dict())
    m.freeze("keypoints")
    data = FakePairs(20, seed=3, space=src.space)
    cache = m.cache(data, 2, batch=8)
    assert len(cache) == 40 and cache.keys[:3] == ("kp", "spread", "context")
    b = cache[list(range(20, 25))]  # the second pass, as a batch
    m.eval()  # no dropout: the same head on the same inputs
    with torch.no_grad():
        want = m.keypoints(torch.stack([data[i]["human"] for i in range(5)]))
        assert torch.allclose(b["kp"], want, atol=1e-5)  # FakePairs does not augment
        q_cached = m.predict(b)[0]
        q_crops = m.predict({k: torch.stack([data[i][k] for i in range(5)]) for k in m.input_keys})[
            0
        ]
    assert torch.allclose(q_cached, q_crops, atol=1e-3)  # context stored in half precision
    out = tmp_path / "cached"
    cfg = TrainConfig.of(
        data="fake:160", out=str(out), variant="keypose", epochs=2, batch_size=16, threads=1,
        init=str(keypose_run), freeze="keypoints", cache_passes=2,
    )  # fmt: skip
    train(cfg)
    from shadowmap.learning.runs import LOG_FILE, read_log

    rows = read_log(out / LOG_FILE)
    assert len(rows) == 2 and float(rows[1]["train_joints"]) < float(rows[0]["train_joints"])
    tuned = load_run(out)
    for a, b in zip(
        tuned.model.keypoints.parameters(), src.model.keypoints.parameters(), strict=True
    ):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="cache_passes needs --freeze"):
        TrainConfig.of(data="d", out="o", variant="keypose", cache_passes=2).validate()


def test_an_ensemble_heads_members_are_plain_heads_averaged():
    sp = toy_space()
    torch.manual_seed(0)
    kp, spread, ctx = torch.randn(6, 21, 3) * 0.3, torch.rand(6, 21, 3), torch.randn(6, 21, 64)
    ens = JointHead(sp, context=64, members=3).eval()
    solo = JointHead(sp, context=64).eval()
    with torch.no_grad():  # member 1's weights into a plain head: the same outputs
        for g, p in zip(ens.modules(), solo.modules(), strict=True):
            if isinstance(p, torch.nn.Linear):
                p.weight.copy_(g.weight[1].T), p.bias.copy_(g.bias[1, 0])
            elif isinstance(p, torch.nn.LayerNorm):
                p.weight.copy_(g.weight[1, 0] * 2), p.bias.copy_(g.bias[1, 0] + 0.5)
                g.weight[1].mul_(2), g.bias[1].add_(0.5)  # not the default: each member's own
        members = ens.members_raw(kp, spread, ctx)
        assert members.shape == (3, 6, sp.n_active)
        torch.testing.assert_close(members[1], solo.raw(kp, spread, ctx), rtol=1e-5, atol=1e-5)
        torch.testing.assert_close(ens.raw(kp, spread, ctx), members.mean(0))
        assert not torch.allclose(members[0], members[1])  # initialised apart
    with pytest.raises(ValueError, match="at least one member"):
        JointHead(sp, members=0)


def test_each_member_learns_on_its_own_loss(tmp_path):
    sp = toy_space()
    m = Keypose(sp, members=2)
    data = FakePairs(8, seed=1, space=sp)
    b = {k: torch.stack([data[i][k] for i in range(8)]) for k in m.input_keys}
    out = m.run(m, b)
    assert out["q_members"].shape == (2, 8, sp.n_active)
    m.loss(out, b)["joints"].backward()
    g = [p.grad for p in m.head.mlp[-1].parameters()]  # the last layer: (members, ...)
    assert all(x is not None and (x.flatten(1).abs().sum(1) > 0).all() for x in g)
    # a member's gradient is its own loss's alone: the other member's output does not enter
    m.zero_grad()
    torch.nn.functional.mse_loss(
        m.run(m, b)["q_members"][0], sp.select(b["joints"]).float()
    ).backward()
    w = m.head.mlp[-1].weight.grad
    assert w[0].abs().sum() > 0 and w[1].abs().sum() == 0
    run = tmp_path / "ens"
    cfg = TrainConfig.of(
        data="fake:160", out=str(run), variant="keypose", epochs=1, batch_size=16,
        threads=1, head_members=2, max_train_batches=2,
    )  # fmt: skip
    train(cfg)
    loaded = load_run(run)
    assert loaded.model.head.members == 2
    meta = export_run(loaded, tmp_path / "export", torchscript=False)
    assert max(meta["max_abs_diff"].values()) < 1e-4  # the ensemble exports as one graph
    from shadowmap.learning.runs import init_weights

    onnx = tmp_path / "export" / "policy.onnx"
    with pytest.raises(ValueError, match="--head-members 2 to fine-tune"):
        init_weights(Keypose(loaded.space), onnx, "keypose", loaded.space)
    plain = Keypose(loaded.space)  # a new one-member head on the ensemble's estimator
    init_weights(plain, onnx, "keypose", loaded.space, estimator_only=True)
    assert same_weights(plain.keypoints, loaded.model.keypoints)
    again = Keypose(loaded.space, members=2)
    init_weights(again, onnx, "keypose", loaded.space)  # the same head: every weight
    assert same_weights(again, loaded.model)
    with pytest.raises(ValueError, match="head_members must be >= 1"):
        TrainConfig.of(data="d", out="o", variant="keypose", head_members=0).validate()


def test_the_head_width_is_a_setting_that_export_and_init_respect(keypose_run, tmp_path):
    from shadowmap.learning.exported import onnx_metadata
    from shadowmap.learning.runs import init_weights

    loaded = head_on(keypose_run, tmp_path / "narrow", head_members=2, head_width=24)
    assert loaded.model.head.hidden == 24
    assert loaded.model.head.mlp[0].weight.shape[-1] == 24
    export_run(loaded, tmp_path / "export", torchscript=False)
    onnx = tmp_path / "export" / "policy.onnx"
    assert onnx_metadata(onnx)["model"]["head_width"] == 24
    with pytest.raises(ValueError, match="--head-width 24 to fine-tune"):
        init_weights(Keypose(loaded.space, members=2), onnx, "keypose", loaded.space)
    again = Keypose(loaded.space, members=2, head_width=24)
    init_weights(again, onnx, "keypose", loaded.space)
    assert same_weights(again, loaded.model)
    wide = Keypose(loaded.space)  # a new, default head on the narrow model's estimator
    init_weights(wide, onnx, "keypose", loaded.space, estimator_only=True)
    assert same_weights(wide.keypoints, loaded.model.keypoints)
    with pytest.raises(ValueError, match="head_width must be >= 1"):
        TrainConfig.of(data="d", out="o", variant="keypose", head_width=0).validate()


def test_a_head_that_reads_bones_trains_exports_and_reloads(keypose_run, tmp_path):
    from shadowmap.learning.exported import onnx_metadata
    from shadowmap.learning.runs import init_weights

    loaded = head_on(keypose_run, tmp_path / "bones", head_bones=True)
    assert loaded.model.head.bones
    src = load_run(keypose_run)
    assert same_weights(loaded.model.keypoints, src.model.keypoints)  # under a new head
    info = export_run(loaded, tmp_path / "export", torchscript=False)
    assert info["max_abs_diff"]["onnx"] < 1e-4
    onnx = tmp_path / "export" / "policy.onnx"
    assert onnx_metadata(onnx)["model"]["head_bones"] is True
    again = Keypose(loaded.space, bones=True)
    init_weights(again, onnx, "keypose", loaded.space)
    assert same_weights(again, loaded.model)
    with pytest.raises(ValueError):
        init_weights(Keypose(loaded.space), onnx, "keypose", loaded.space)
    plain = Keypose(loaded.space)  # a positions-only head on its estimator
    init_weights(plain, onnx, "keypose", loaded.space, estimator_only=True)
    assert same_weights(plain.keypoints, src.model.keypoints)
    # the other way: a bones head from a run without, its head widened at weight 0
    widened = Keypose(loaded.space, bones=True)
    init_weights(widened, keypose_run, "keypose", loaded.space, estimator_only=True)
    crops = torch.rand(2, 1, 100, 100) * 2 - 1
    with torch.no_grad():
        new, old = widened.policy().eval()(crops), src.model.policy().eval()(crops)
    assert torch.allclose(new, old, atol=1e-5)


def test_a_frozen_estimator_takes_an_ensemble_head(keypose_run, tmp_path):
    src = load_run(keypose_run)
    assert src.model.head.members == 1
    tuned = head_on(keypose_run, tmp_path / "ens", head_members=3)
    assert tuned.model.head.members == 3
    assert same_weights(tuned.model.keypoints, src.model.keypoints)  # a new 3-member head


def test_the_bundled_model_loads_for_fine_tuning():
    import onnx

    from shadowmap.learning.export import check_outputs
    from shadowmap.learning.exported import onnx_metadata
    from shadowmap.learning.joints import JointSpace
    from shadowmap.learning.runs import init_weights
    from shadowmap.spec import BUNDLED_MODEL

    meta = onnx_metadata(BUNDLED_MODEL)
    space = JointSpace.from_dict(meta["joint_space"])
    names = [i.name for i in onnx.load(str(BUNDLED_MODEL)).graph.initializer]
    head = meta.get("model", {})  # exports before 2026-12-22 do not record it
    context = head.get("head_context", any(".head.project." in n for n in names))
    model = Keypose(
        space,
        context=context,
        members=head.get("head_members", 1),
        head_width=head.get("head_width", 512),
        center=head.get("crop_center", False),
    )
    init_weights(model, "bundled", "keypose", space)
    assert check_outputs(model.policy().eval(), BUNDLED_MODEL, None)["onnx"] < 1e-4


def test_the_centre_term_is_the_part_of_a_point_the_crop_does_not_show():
    from shadowmap.learning.keypose import HALF_CUBE_MM, add_center_term
    from shadowmap.vision.crop import view_ratios

    rng = np.random.default_rng(3)
    c = np.stack(
        [rng.uniform(-250, 250, 6), rng.uniform(-200, 200, 6), rng.uniform(350, 900, 6)], 1
    )
    kp = c[:, None] + rng.normal(0, 40, (6, 21, 3))  # hands around their crop centres (mm)
    # what a crop shows of a point: its view ratio offset and its depth
    r, z = view_ratios(kp, c), kp[..., 2:3]
    seen = np.concatenate([r * z, z - c[:, None, 2:3]], -1) / HALF_CUBE_MM
    full = add_center_term(torch.tensor(seen), torch.tensor(c)).numpy() * HALF_CUBE_MM
    assert np.allclose(full, kp - c[:, None], atol=1e-6)
    # on the optical axis there is nothing to add
    on_axis = torch.tensor([[0.0, 0.0, 600.0]])
    x = torch.randn(1, 21, 3)
    assert torch.equal(add_center_term(x, on_axis), x)


def test_a_model_that_reads_the_crop_centre_trains_exports_and_deploys(keypose_run, tmp_path):
    from shadowmap.learning.exported import load_model, onnx_metadata
    from shadowmap.teleop.predictor import load_predictor

    loaded = head_on(keypose_run, tmp_path / "centre", crop_center=True)
    policy = loaded.model.policy()
    assert policy.takes_center
    crops, center = torch.rand(3, 1, 100, 100) * 2 - 1, torch.tensor([[120.0, -80.0, 500.0]] * 3)
    with torch.no_grad():
        q = policy(crops, center)
        assert not torch.allclose(q, policy(crops, center * torch.tensor([0.0, 0.0, 1.0])))
    with pytest.raises(ValueError, match="reads the crop's centre"):
        policy(crops)
    export_run(loaded, tmp_path / "export")  # checks ONNX and TorchScript against torch
    onnx = tmp_path / "export" / "policy.onnx"
    assert "center: float32 (N, 3)" in onnx_metadata(onnx)["input"]
    # evaluation feeds the batch's centres to the exported model as to the run
    ds = FakePairs(24, space=loaded.space)
    a = predict(loaded, ds).q_pred
    b = predict(load_model(onnx), ds).q_pred
    assert np.abs(a - b).max() < 1e-4
    # teleop's predictors take the centre, and say so when it is missing
    for backend in ("onnx", "torch"):
        p, _ = load_predictor(tmp_path / "export", backend=backend)
        assert p.takes_center
        got = p.predict(crops[0, 0].numpy(), center[0].numpy())
        assert np.abs(got - q[0].numpy()).max() < 1e-4
        with pytest.raises(ValueError, match="reads the crop's centre"):
            p.predict(crops[0, 0].numpy())
    # --init from that export: the whole model, centre and all
    again = Keypose(loaded.space, center=True)
    from shadowmap.learning.runs import init_weights

    init_weights(again, onnx, "keypose", loaded.space)
    assert same_weights(again, loaded.model)
    with pytest.raises(ValueError, match="only keypose reads the crop's centre"):
        TrainConfig.of(data="d", out="o", variant="hard-late", crop_center=True).validate()


def test_the_bundled_models_record_matches_its_commands():
    """keypose.json: one entry per training command in every per-stage list, each the
    command's own --data and --epochs, and every folder trained on among its sets."""
    import json
    import re

    from shadowmap.spec import BUNDLED_MODEL

    record = json.loads(BUNDLED_MODEL.with_name("keypose.json").read_text())
    runs = [c for c in record["made_by"] if c.startswith("shadowmap train ")]
    training = record["training"]
    assert [re.search(r"--data (\S+)", c).group(1) for c in runs] == training["data"]
    assert [int(re.search(r"--epochs (\d+)", c).group(1)) for c in runs] == training["epochs"]
    assert len(training["minutes_2_cores"]) == len(training["best_epoch"]) == len(runs)
    assert all(b < e for b, e in zip(training["best_epoch"], training["epochs"], strict=True))
    folders = {f for d in training["data"] for f in d.split(",")}
    assert folders <= set(training["sets"])
