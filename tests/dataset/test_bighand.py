"""BigHand builds: a resume refuses inputs that changed since the build began."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from shadowmap.data.bighand import write_bighand
from shadowmap.dataset import StoreError, build
from shadowmap.dataset.pipeline import PipelineConfig, TeachNetPairs


def _start(root, out):
    """Creates (or resumes) the store without building a chunk: only the spec check runs."""
    producer = TeachNetPairs(PipelineConfig("bighand", root=str(root)))
    return build(out, producer, chunk=2, progress=False, max_chunks=0)


def test_resume_refuses_changed_annotations_or_images(tmp_path, rng):
    root, out = tmp_path / "bighand", tmp_path / "d"
    kp = rng.uniform(-50, 50, (4, 21, 3)) + [0, 0, 500]
    depth = rng.integers(0, 900, (4, 480, 640)).astype(np.uint16)
    write_bighand(root, kp, depth, subjects=[1, 1, 2, 2])
    assert _start(root, out)["chunks"] == 2
    _start(root, out)  # unchanged: resumes
    ann = root / "Subject_2" / "annotation.txt"
    original = ann.read_bytes()
    ann.write_bytes(original.replace(b"\t", b" ", 1))  # other bytes, same frames
    with pytest.raises(StoreError, match=r"annotation_sha256\.Subject_2/annotation\.txt"):
        _start(root, out)
    ann.write_bytes(original)
    _start(root, out)
    image = root / "Subject_1" / "image_D00000002.png"
    cv2.imwrite(str(image), depth[0])
    stat = image.stat()
    os.utime(image, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    changed = r"image_size_mtime\.Subject_1/annotation\.txt.*input files changed"
    with pytest.raises(StoreError, match=changed) as e:
        _start(root, out)
    assert "Subject_2" not in str(e.value)
