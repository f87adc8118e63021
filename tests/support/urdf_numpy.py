"""An independent forward kinematics straight from URDF text, for tests."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_angle(a: np.ndarray, t: float) -> np.ndarray:
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * k @ k


class NumpyFK:
    def __init__(self, xml: str):
        root = ET.fromstring(xml)
        self.joints = []
        for j in root.iter("joint"):
            o = j.find("origin")
            xyz = [float(v) for v in (o.get("xyz") if o is not None else "0 0 0").split()]
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            ax = j.find("axis")
            axis = [float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()]
            t = np.eye(4)
            t[:3, :3], t[:3, 3] = _rpy(*rpy), xyz
            self.joints.append(
                dict(
                    name=j.get("name"),
                    type=j.get("type"),
                    parent=j.find("parent").get("link"),
                    child=j.find("child").get("link"),
                    origin=t,
                    axis=np.array(axis),
                )
            )

    def poses(self, values: dict[str, float]) -> dict[str, np.ndarray]:
        children = {j["child"] for j in self.joints}
        roots = {j["parent"] for j in self.joints} - children
        out = {r: np.eye(4) for r in roots}
        pending = list(self.joints)
        while pending:
            for j in list(pending):
                if j["parent"] in out:
                    m = np.eye(4)
                    if j["type"] in ("revolute", "continuous"):
                        m[:3, :3] = _axis_angle(j["axis"], values.get(j["name"], 0.0))
                    out[j["child"]] = out[j["parent"]] @ j["origin"] @ m
                    pending.remove(j)
        return out
