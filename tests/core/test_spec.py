"""shadowmap.spec: the one home of the Shadow and BigHand facts.

It must say exactly what the Rust core's spec says (``_core.SPEC``), and no
other module may keep its own copy of the joint or keypoint lists.
"""

from __future__ import annotations

import ast
import re
import typing
from pathlib import Path

import pytest

from shadowmap import _core, spec
from shadowmap.retarget import RetargetOptions

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "python" / "shadowmap"


def test_spec_is_the_cores():
    s = _core.SPEC
    assert spec.JOINT_NAMES == tuple(s["shadow_joints"]) and len(spec.JOINT_NAMES) == 24
    assert spec.TEACHNET_JOINTS == tuple(s["teachnet_joints"]) and len(spec.TEACHNET_JOINTS) == 22
    assert spec.FINGERS == tuple(s["fingers"])
    assert spec.KEYPOINT_KINDS == tuple(map(tuple, s["keypoint_kinds"]))
    assert list(zip(spec.KEYPOINT_NAMES, spec.KEYPOINT_LINKS, strict=True)) == [
        tuple(k) for k in s["keypoints"]
    ]
    assert spec.WRIST_JOINTS == tuple(s["wrist_joints"]) == ("WRJ2", "WRJ1")
    assert spec.DISTAL_JOINTS == tuple(map(tuple, s["distal_joints"]))
    assert spec.COUPLED == tuple(map(tuple, s["coupled_pairs"]))
    assert {m: dict(j) for m, j in spec.HELD_JOINTS.items()} == s["held_joints"]
    assert spec.BIGHAND_JOINTS == tuple(s["bighand_joints"]) and len(spec.BIGHAND_JOINTS) == 21
    assert spec.BIGHAND_FINGERS == tuple(s["bighand_fingers"])
    assert spec.BIGHAND_OF_FINGER == tuple(map(tuple, s["bighand_of_finger"]))
    assert spec.BIGHAND_PALM == tuple(s["bighand_palm"])


def test_public_names_are_the_specs():
    import shadowmap
    from shadowmap.data import BIGHAND_JOINTS
    from shadowmap.teleop import coupled_pairs

    assert shadowmap.JOINT_NAMES is spec.JOINT_NAMES
    assert shadowmap.TEACHNET_JOINT_NAMES is spec.TEACHNET_JOINTS
    assert shadowmap.FINGERS is spec.FINGERS
    assert shadowmap.KEYPOINT_NAMES is spec.KEYPOINT_NAMES
    assert shadowmap.KEYPOINT_LINKS is spec.KEYPOINT_LINKS
    assert shadowmap.BIGHAND_NAMES is spec.BIGHAND_JOINTS is BIGHAND_JOINTS
    pairs = coupled_pairs(spec.JOINT_NAMES)
    assert pairs == [(spec.joint_index(a), spec.joint_index(b)) for a, b in spec.COUPLED]


def test_the_facts_agree():
    # the per-finger indices name each finger's MCP, PIP, DIP, TIP
    for letter, idx in zip(spec.BIGHAND_FINGERS, spec.BIGHAND_OF_FINGER, strict=True):
        names = [spec.BIGHAND_JOINTS[i] for i in idx]
        assert names == [letter + k for k in ("MCP", "PIP", "DIP", "TIP")]
    assert [spec.BIGHAND_JOINTS[i] for i in spec.BIGHAND_PALM] == ["Wrist", "IMCP", "MMCP", "RMCP"]
    joints = set(spec.JOINT_NAMES)
    assert set(spec.WRIST_JOINTS) <= joints
    assert all(a in joints and b in joints for a, b in spec.DISTAL_JOINTS)
    assert set(spec.COUPLED) <= set(spec.DISTAL_JOINTS)
    for held in spec.HELD_JOINTS.values():
        assert set(held) <= {j1 for j1, _ in spec.DISTAL_JOINTS}
    # "coupled" ties exactly the tendon-coupled pairs and holds the rest
    coupled = spec.HELD_JOINTS["coupled"]
    assert {j for j, r in coupled.items() if r == "follows_j2"} == {a for a, _ in spec.COUPLED}
    # the modes are the retargeter's `distal` option values
    hints = typing.get_type_hints(RetargetOptions)
    assert set(typing.get_args(hints["distal"])) == set(spec.DISTAL_MODES)


@pytest.mark.parametrize("distal", ["fixed", "coupled", "free"])
def test_roles_partition_the_joints(distal):
    fixed = spec.fixed_joints(distal, 0.3, (0.1, -0.2))
    tied = spec.tied_joints(distal, 0.5)
    active = spec.active_joints(distal)
    assert sorted([*fixed, *tied, *active]) == sorted(spec.JOINT_NAMES)
    assert fixed["WRJ2"] == 0.1 and fixed["WRJ1"] == -0.2
    assert len(active) == {"fixed": 17, "coupled": 17, "free": 22}[distal]
    assert all(src == j[:2] + "J2" and r == 0.5 for j, (src, r) in tied.items())


def test_index_helpers():
    assert spec.joint_index("THJ1") == 23 and spec.joint_indices(["WRJ2", "FFJ4"]) == [0, 2]
    assert spec.bighand_index("TTIP") == 8 and spec.bighand_indices(["Wrist", "PTIP"]) == [0, 20]
    with pytest.raises(KeyError, match="FFJ9"):
        spec.joint_index("FFJ9")
    with pytest.raises(KeyError, match="XTIP"):
        spec.bighand_index("XTIP")


def _literal_lists(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            yield (
                node.lineno,
                [
                    e.value
                    for e in node.elts
                    if isinstance(e, ast.Constant) and isinstance(e.value, str)
                ],
            )


@pytest.mark.parametrize(
    "names", [spec.BIGHAND_JOINTS, spec.JOINT_NAMES], ids=["bighand", "shadow"]
)
def test_no_module_keeps_its_own_list(names):
    """A literal list of four or more of these names anywhere in the package
    is a copy that would have to change with the spec."""
    known = set(names)
    copies = [
        f"{path.relative_to(REPO)}:{line}"
        for path in sorted(PACKAGE.rglob("*.py"))
        for line, strings in _literal_lists(path)
        if len(known.intersection(strings)) >= 4
    ]
    assert not copies, f"lists of {names[1]}... outside shadowmap.spec: {copies}"


def test_rust_keeps_the_lists_in_spec_rs():
    quoted = re.compile(r'"([A-Za-z0-9]+)"')
    bighand = set(spec.BIGHAND_JOINTS)
    held = set(spec.WRIST_JOINTS) | {j1 for j1, _ in spec.DISTAL_JOINTS}
    home = REPO / "rust" / "src" / "spec.rs"
    for path in sorted((REPO / "rust" / "src").rglob("*.rs")):
        words = set(quoted.findall(path.read_text())) if path != home else set()
        assert len(words & bighand) < 4, f"{path.relative_to(REPO)} lists BigHand names"
        assert len(words & held) < 4, f"{path.relative_to(REPO)} lists the held joints"
