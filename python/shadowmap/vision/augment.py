"""Training augmentation of normalised hand crops (the paper's): in-plane
rotation about the crop centre and a depth shift of the hand pixels, with the
camera-frame keypoints and the crop centre moved the same way, so they stay
consistent with the image and the rotation moves the hand rigidly.
"""

from __future__ import annotations

import cv2
import numpy as np

from .crop import view_ratios
from .normalise import BACKGROUND


def augment(
    human: np.ndarray,
    keypoints: np.ndarray | None,
    center: np.ndarray | None,
    angle_deg: float,
    shift_mm: float,
    cube_z_mm: float,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Rotates the normalised crop ``human`` by ``angle_deg`` (counter-clockwise
    as displayed) and shifts its hand depths by ``shift_mm``.

    ``keypoints`` (21, 3) mm and the crop centre ``center`` (3,) mm, both in
    the camera frame, are moved the same way (see :func:`augment_batch`).
    Returns (crop, keypoints, centre), the last two None when not given.
    """
    imgs = np.array(human, np.float32)[None]
    kp = None if keypoints is None else np.asarray(keypoints, np.float32)[None]
    c = None if center is None else np.asarray(center, np.float64)[None]
    moved = augment_batch(imgs, kp, c, np.array([angle_deg]), np.array([shift_mm]), cube_z_mm)
    if moved is None:
        return imgs[0], None, None
    return imgs[0], moved[0][0], moved[1][0]


def augment_batch(
    images: np.ndarray,
    keypoints: np.ndarray | None,
    centers: np.ndarray | None,
    angles_deg: np.ndarray,
    shifts_mm: np.ndarray,
    cube_z_mm: float,
) -> tuple[np.ndarray, np.ndarray] | None:
    """In place on ``images`` (n, H, W); returns the moved keypoints (n, 21, 3) float32
    and crop centres (n, 3) float32 (None without keypoints or centres).

    Nearest-neighbour rotation about the crop centre (no depths invented
    across the silhouette), rotated-in corners set to background, then the
    hand pixels shifted in depth (past the far face they become background).
    A crop pixel's offset from the crop centre is ``n*zc/cube`` times
    ``(x/z - xc/zc, y/z - yc/zc)`` on both axes, so rotating those ratios
    moves the keypoints exactly with the image; the shift adds to z at fixed
    pixel.

    The rotation is a roll of the camera about its optical axis: every view
    ratio ``x/z`` turns, the crop centre's too, so the hand turns rigidly and
    its joint labels stay true. Turning only the offsets from a fixed centre
    (as until 2026-12-23) shows the same image but shears an off-axis hand:
    ``x - xc`` gains ``(I - R) (xc/zc) (z - zc)``, a median 9 mm per point
    at 90 degrees and 47 mm for a hand's farthest point at 180
    (studies/augment_shear.py; docs/teachnet.md, "Rigid augmentation").
    The depth shift keeps the centre (it stands for the tracker's depth
    error) and scales the hand laterally by ``(z + dz) / z``, at most 4 %
    for 20 mm at 500 mm.
    """
    rot = _turn(images, angles_deg)
    shift = (np.asarray(shifts_mm, np.float32) / np.float32(cube_z_mm / 2.0))[:, None, None]
    hand = images < BACKGROUND
    images += np.where(hand, shift, np.float32(0.0))
    np.clip(images, -1.0, BACKGROUND, out=images)
    if keypoints is None or centers is None:
        return None
    kp = np.asarray(keypoints, np.float64)
    c = np.asarray(centers, np.float64)
    z = kp[..., 2:3]
    # the ratios and the centre's direction turn together: a camera roll
    center_dir = _turned_direction(rot, c)
    rotated = np.einsum("nij,nkj->nki", rot, view_ratios(kp, c))
    dz = np.asarray(shifts_mm, np.float64)[:, None, None]
    xy = (rotated + center_dir[:, None, :]) * (z + dz)
    moved_kp = np.concatenate([xy, z + dz], axis=-1).astype(np.float32)
    moved_c = np.concatenate([center_dir * c[:, 2:3], c[:, 2:3]], axis=-1).astype(np.float32)
    return moved_kp, moved_c


def _turn(images: np.ndarray, angles_deg: np.ndarray) -> np.ndarray:
    """Turns (n, H, W) ``images`` in place about their centres (nearest
    neighbour, rotated-in corners background); returns the (n, 2, 2) turns."""
    n, h, w = images.shape
    angles = np.asarray(angles_deg, np.float64).reshape(-1)
    rot = np.empty((n, 2, 2))
    for j in range(n):
        m = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), float(angles[j]), 1.0)
        rot[j] = m[:, :2]
        if angles[j] != 0.0:  # the identity turn is exact: skip it
            images[j] = cv2.warpAffine(
                images[j],
                m,
                (w, h),
                flags=cv2.INTER_NEAREST,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=BACKGROUND,
            )
    return rot


def _turned_direction(rot: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The crop centres' view ratios (x/z, y/z) turned by the (n, 2, 2) matrices."""
    return np.einsum("nij,nj->ni", rot, c[:, :2] / c[:, 2:3])


def rolled(
    crops: np.ndarray, centers: np.ndarray, angles_deg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised crops (N, H, W) and their centres (N, 3) mm as the camera
    would see them rolled by ``angles_deg`` (N,) about its optical axis:
    new (N, H, W) float32 crops and (N, 3) float32 centres.

    A roll moves the hand rigidly, so each rolled crop has the joint angles
    of its original, and a model's joints over rolled copies of a crop may
    be averaged (``--rolls`` of ``teleop`` and ``evaluate``). The turn is
    :func:`augment_batch`'s without its depth shift; angle 0 copies the crop.
    """
    images = np.array(crops, np.float32)
    c = np.asarray(centers, np.float64).reshape(-1, 3)
    n_angles = np.size(angles_deg)
    if not len(images) == len(c) == n_angles:
        raise ValueError(f"rolled: {len(images)} crops, {len(c)} centres, {n_angles} angles")
    rot = _turn(images, angles_deg)
    d = _turned_direction(rot, c)
    moved = np.concatenate([d * c[:, 2:3], c[:, 2:3]], axis=-1).astype(np.float32)
    return images, moved


def rolled_copies(
    crop: np.ndarray, center: np.ndarray, angles_deg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """K rolled copies (:func:`rolled`) of one crop (H, W) and its centre
    (3,) mm, one per angle: (K, H, W) float32 and (K, 3) float32."""
    angles = np.asarray(angles_deg, np.float64).reshape(-1)
    k = len(angles)
    crops = np.broadcast_to(np.asarray(crop, np.float32), (k, *np.shape(crop)))
    centers = np.broadcast_to(np.asarray(center, np.float64).reshape(1, 3), (k, 3))
    return rolled(crops, centers, angles)
