"""The bundled Shadow hand URDF with the real STL meshes as visuals.

The meshes come from the PyPI package gymnasium-robotics (Apache-2.0;
``envs/assets/stls/hand``), whose MuJoCo model places them in body frames
that match our links, except the thumb's (rotated +90 deg about its z) and
the forearm's (origin 0.256 m below the wrist there). A benchmark and test
fixture, not a calibrated model: LF and thumb bases differ by ~2 mm.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

import shadowmap

# link -> (mesh file, xyz, rpy, scale), from gymnasium-robotics' robot.xml.
_MM = 0.001
MESHES = {
    "forearm": ("forearm_electric.stl", (0, 0, 0.21301 - 0.256 + 0.04), (0, 0, 1.57), 1.0),
    "wrist": ("wrist.stl", (0, 0, 0), (0, 0, 0), _MM),
    "palm": ("palm.stl", (0, 0, 0), (0, 0, 0), _MM),
    "lfmetacarpal": ("lfmetacarpal.stl", (0, 0, 0), (0, 0.9599, 0), _MM),
    "thproximal": ("TH3_z.stl", (0, 0, 0), (0, 0, 1.5708), _MM),
    "thmiddle": ("TH2_z.stl", (0, 0, 0), (0, 0, 1.5708), _MM),
    "thdistal": ("TH1_z.stl", (0, 0, 0), (0, 0, 1.5708), _MM),
}
for _f in ("ff", "mf", "rf", "lf"):
    MESHES[f"{_f}knuckle"] = ("knuckle.stl", (0, 0, 0), (0, 0, 0), _MM)
    MESHES[f"{_f}proximal"] = ("F3.stl", (0, 0, 0), (0, 0, 0), _MM)
    MESHES[f"{_f}middle"] = ("F2.stl", (0, 0, 0), (0, 0, 0), _MM)
    MESHES[f"{_f}distal"] = ("F1.stl", (0, 0, 0.001), (0, 0, 0), _MM)


def mesh_hand_urdf(mesh_dir: str | Path) -> str:
    """URDF text: our kinematics, STL visuals from ``mesh_dir``, primitive collisions."""
    mesh_dir = Path(mesh_dir).resolve()
    root = ET.fromstring(shadowmap._core.SHADOW_HAND_URDF)
    for link in root.iter("link"):
        spec = MESHES.get(link.get("name"))
        if spec is None:
            continue
        name, xyz, rpy, s = spec
        if not (mesh_dir / name).is_file():
            raise FileNotFoundError(f"{mesh_dir / name} (see bench/mesh_hand.py)")
        for v in link.findall("visual"):
            link.remove(v)
        vis = ET.SubElement(link, "visual")
        ET.SubElement(vis, "origin", xyz=" ".join(map(str, xyz)), rpy=" ".join(map(str, rpy)))
        geom = ET.SubElement(vis, "geometry")
        ET.SubElement(geom, "mesh", filename=str(mesh_dir / name), scale=f"{s} {s} {s}")
    return ET.tostring(root, encoding="unicode")


def _stl_triangles(path: Path) -> np.ndarray:
    """(T, 3, 3) float32 corners of a binary STL (the hand's files are binary)."""
    raw = path.read_bytes()
    n = int(np.frombuffer(raw, "<u4", 1, 80)[0])
    rec = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    return np.frombuffer(raw, rec, n, 84)["v"].copy()


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


class PosedMeshes:
    """The mesh hand's triangles in the root frame for a configuration: what
    a ray caster with one world-frame scene (Open3D) must rebuild per pose."""

    def __init__(self, hand, mesh_dir: str | Path):
        mesh_dir = Path(mesh_dir)
        self.links = [n for n in hand.link_names if n in MESHES]
        self.local = []  # per link: (T*3, 3) corners in the link frame
        for name in self.links:
            file, xyz, rpy, s = MESHES[name]
            # Scaled in f32 like the loader, then placed by the visual origin.
            tri = (_stl_triangles(mesh_dir / file).reshape(-1, 3) * np.float32(s)).astype(float)
            self.local.append(tri @ _rpy(*rpy).T + np.asarray(xyz, float))
        self.hand = hand

    def triangles(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(V, 3) float32 vertices and (T, 3) uint32 indices, posed at ``q``."""
        poses = self.hand.link_poses(q, self.links)
        verts = np.concatenate(
            [p @ m[:3, :3].T + m[:3, 3] for p, m in zip(self.local, poses, strict=True)]
        )
        idx = np.arange(len(verts), dtype=np.uint32).reshape(-1, 3)
        return verts.astype(np.float32), idx


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="Writes the mesh hand's URDF (bench/render.rs).")
    ap.add_argument("--mesh-dir", required=True, help="gymnasium-robotics' envs/assets/stls/hand")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    Path(a.out).write_text(mesh_hand_urdf(a.mesh_dir))
    print(f"wrote {a.out}")
