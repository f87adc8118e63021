"""BigHand2.2M reader and writer: round trips, layouts and malformed input."""

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from shadowmap.data.bighand import (
    BIGHAND_JOINTS,
    BigHandFormatError,
    BigHandReader,
    write_bighand,
)
from shadowmap.vision import Intrinsics


def _frames(rng, n):
    kp = rng.uniform(-100, 100, (n, 21, 3))
    kp[..., 2] = rng.uniform(200, 800, (n, 21))
    depth = rng.integers(0, 2000, (n, 480, 640)).astype(np.uint16)
    return kp, depth


def test_round_trip_subjects_layout(tmp_path, rng):
    kp, depth = _frames(rng, 6)
    subjects = [3, 3, 7, 3, 7, 7]
    write_bighand(tmp_path, kp, depth, subjects)
    reader = BigHandReader(tmp_path)
    frames = list(reader)
    assert len(frames) == len(reader) == 6
    by_subject = {3: [0, 1, 3], 7: [2, 4, 5]}
    order = by_subject[3] + by_subject[7]  # files are read in sorted order
    for fr, i in zip(frames, order, strict=True):
        assert fr.subject == subjects[i]
        np.testing.assert_allclose(fr.keypoints, kp[i], atol=1e-4)
        np.testing.assert_array_equal(fr.depth(), depth[i])
    # Random access agrees with streaming, line numbers included.
    for j in (0, 4, -1):
        assert reader[j].source == frames[j].source
        np.testing.assert_array_equal(reader[j].keypoints, frames[j].keypoints)
    with pytest.raises(IndexError):
        reader[6]


def test_round_trip_single_layout(tmp_path, rng):
    kp, depth = _frames(rng, 3)
    write_bighand(tmp_path, kp, depth, layout="single")
    assert (tmp_path / "Training_Annotation.txt").is_file()
    assert (tmp_path / "images" / "image_D00000001.png").is_file()
    frames = list(BigHandReader(tmp_path / "Training_Annotation.txt"))
    assert [f.name for f in frames] == [f"image_D{i:08d}.png" for i in (1, 2, 3)]
    assert all(f.subject is None for f in frames)
    np.testing.assert_allclose(np.stack([f.keypoints for f in frames]), kp, atol=1e-4)


def _write_line(path: Path, name: str, values) -> None:
    with open(path, "a") as f:
        f.write(name + " " + " ".join(str(v) for v in values) + "\n")


def test_any_file_name_blank_lines_and_subject_from_file_name(tmp_path, rng):
    ann = tmp_path / "subject_12.txt"
    vals = np.abs(rng.normal(300, 10, 63))
    _write_line(ann, "a.png", vals)
    with open(ann, "a") as f:
        f.write("\n\n")
    _write_line(ann, "b.png", vals)
    reader = BigHandReader(ann, check_images=False)
    frames = list(reader)
    assert [f.source[1] for f in frames] == [1, 4]
    assert reader[1].source[1] == 4
    assert frames[0].subject == 12
    assert len(BIGHAND_JOINTS) == 21


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("x.png " + " ".join(["1"] * 62), "expected 64 tokens"),
        ("x.png " + " ".join(["1"] * 61 + ["abc", "1"]), "non-numeric value 'abc'"),
        ("x.png " + " ".join(["1"] * 62 + ["nan"]), "non-finite"),
        ("x.png " + " ".join(["1"] * 62 + ["-5"]), "non-positive depth"),
    ],
)
def test_malformed_lines_name_file_and_line(tmp_path, line, message):
    ann = tmp_path / "Training_Annotation.txt"
    ok = "ok.png " + " ".join(["100"] * 63)
    ann.write_text(ok + "\n" + line + "\n" + ok + "\n")
    with pytest.raises(BigHandFormatError, match=message) as e:
        list(BigHandReader(ann, check_images=False))
    assert f"{ann}:2:" in str(e.value)
    reader = BigHandReader(ann, check_images=False, errors="skip")
    assert len(list(reader)) == 2
    assert reader.skipped == 1
    assert f"{ann}:2:" in reader.summary() and message.split()[0] in reader.summary()


def test_missing_image(tmp_path, rng):
    kp, depth = _frames(rng, 2)
    write_bighand(tmp_path, kp, depth, layout="single")
    (tmp_path / "images" / "image_D00000002.png").unlink()
    with pytest.raises(BigHandFormatError, match=r"Training_Annotation.txt:2: missing depth image"):
        list(BigHandReader(tmp_path))
    reader = BigHandReader(tmp_path, errors="skip")
    assert [f.name for f in reader] == ["image_D00000001.png"]
    assert reader.skipped == 1


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((480, 640), np.uint8), "16-bit"),
        (np.zeros((480, 640, 3), np.uint16), "single-channel"),
        (np.zeros((240, 320), np.uint16), "expected 640x480, got 320x240"),
    ],
)
def test_bad_pngs_rejected(tmp_path, rng, image, message):
    kp, depth = _frames(rng, 2)
    write_bighand(tmp_path, kp, depth, subjects=[1, 1])
    cv2.imwrite(str(tmp_path / "Subject_1" / "image_D00000002.png"), image)
    reader = BigHandReader(tmp_path)
    with pytest.raises(BigHandFormatError, match=message) as e:
        list(reader.iter_with_depth())
    assert "annotation.txt:2:" in str(e.value)
    skip = BigHandReader(tmp_path, errors="skip")
    assert len(list(skip.iter_with_depth())) == 1 and skip.skipped == 1


def test_intrinsics_override_and_image_dir(tmp_path, rng):
    small = Intrinsics(200.0, 200.0, 80.0, 60.0, 160, 120)
    kp, _ = _frames(rng, 1)
    d = rng.integers(0, 900, (1, 120, 160)).astype(np.uint16)
    write_bighand(tmp_path / "a", kp, d, layout="single", intrinsics=small)
    reader = BigHandReader(
        tmp_path / "a" / "Training_Annotation.txt",
        intrinsics=small,
        image_dir=tmp_path / "a" / "images",
    )
    np.testing.assert_array_equal(next(iter(reader)).depth(), d[0])
    with pytest.raises(BigHandFormatError, match="expected 640x480"):
        next(iter(BigHandReader(tmp_path / "a"))).depth()


def test_writer_rejects_bad_frames(tmp_path, rng):
    kp, depth = _frames(rng, 1)
    with pytest.raises(ValueError, match="uint16"):
        write_bighand(tmp_path, kp, depth.astype(np.float32))
    with pytest.raises(ValueError, match=r"\(21, 3\)"):
        write_bighand(tmp_path, kp[:, :20], depth)
    bad = kp.copy()
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        write_bighand(tmp_path / "b", bad, depth)
    with pytest.raises(ValueError, match="subject"):
        write_bighand(tmp_path / "c", kp, depth, subjects=[None])


def test_missing_source(tmp_path):
    with pytest.raises(FileNotFoundError):
        BigHandReader(tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="no annotation"):
        BigHandReader(tmp_path)


def _png_header_only(path: Path, width: int, height: int, bits: int = 16, colour: int = 0) -> None:
    """A PNG signature and IHDR, no image data: what a decoder would try to allocate."""
    import struct
    import zlib

    ihdr = b"IHDR" + struct.pack(">IIBBBBB", width, height, bits, colour, 0, 0, 0)
    crc = struct.pack(">I", zlib.crc32(ihdr))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + ihdr + crc)


def test_png_header_is_checked_before_decoding(tmp_path, monkeypatch):
    ann = tmp_path / "Training_Annotation.txt"
    ann.write_text("huge.png " + " ".join(["100"] * 63) + "\n")
    (tmp_path / "images").mkdir()
    _png_header_only(tmp_path / "images" / "huge.png", 20000, 20000)

    def no_decoding(*args, **kwargs):
        raise AssertionError("decoded before the size check")

    monkeypatch.setattr(cv2, "imread", no_decoding)
    with pytest.raises(BigHandFormatError, match="expected 640x480, got 20000x20000") as e:
        list(BigHandReader(ann).iter_with_depth())
    assert f"{ann}:1:" in str(e.value) and "huge.png" in str(e.value)
    _png_header_only(tmp_path / "images" / "huge.png", 640, 480, bits=8, colour=2)
    with pytest.raises(BigHandFormatError, match="16-bit PNG .*got 8-bit RGB"):
        list(BigHandReader(ann).iter_with_depth())
    (tmp_path / "images" / "huge.png").write_bytes(b"GIF89a" + bytes(100))
    with pytest.raises(BigHandFormatError, match="huge.png: not a PNG"):
        list(BigHandReader(ann).iter_with_depth())


@pytest.mark.parametrize("block", [1, 2, 5, 64, 1 << 24])
def test_index_and_iterator_share_one_line_rule(tmp_path, monkeypatch, block):
    import shadowmap.data.bighand as bighand

    monkeypatch.setattr(bighand, "_BLOCK", block)
    vals = " ".join(["100"] * 63)
    lines = ["a.png " + vals + "\r\n", "\r\n", "  \t \r\n", "b.png " + vals + "\r"]
    lines += ["\r", "c.png " + vals + "\n", " \n", "\t\r", "d.png " + vals + "\r\r\n"]
    lines += ["e.png " + vals]  # no line end at the end of the file
    ann = tmp_path / "ann.txt"
    ann.write_bytes("".join(lines).encode())
    reader = BigHandReader(ann, check_images=False)
    streamed = [(f.name, f.source[1]) for f in reader]
    want = [("a.png", 1), ("b.png", 4), ("c.png", 6), ("d.png", 9), ("e.png", 11)]
    assert streamed == want
    assert len(reader) == len(want)
    assert [(reader[i].name, reader[i].source[1]) for i in range(len(reader))] == want


@pytest.mark.parametrize("name", ["../outside.png", "{absolute}", "sub/../../outside.png"])
@pytest.mark.parametrize("check_images", [True, False])
def test_image_names_outside_the_dataset_are_refused(tmp_path, name, check_images):
    ann = tmp_path / "data" / "Training_Annotation.txt"
    ann.parent.mkdir()
    (tmp_path / "outside.png").write_bytes(b"")
    (ann.parent / "ok.png").write_bytes(b"")
    vals = " ".join(["100"] * 63)
    name = name.format(absolute=tmp_path / "outside.png")
    ann.write_text(f"ok.png {vals}\n{name} {vals}\n")
    with pytest.raises(BigHandFormatError, match="leaves the dataset folder") as e:
        list(BigHandReader(ann, check_images=check_images))
    assert f"{ann}:2:" in str(e.value)
    with pytest.raises(BigHandFormatError, match=f"{ann}:2:"):
        BigHandReader(ann, check_images=check_images)[1]


def test_line_rule_on_random_text(tmp_path, monkeypatch):
    import shadowmap.data.bighand as bighand

    rng = np.random.default_rng(0)
    path = tmp_path / "t.txt"
    for _ in range(200):
        raw = bytes(rng.choice(list(b"x \t\r\n\x0b"), int(rng.integers(0, 40))))
        path.write_bytes(raw)
        monkeypatch.setattr(bighand, "_BLOCK", int(rng.integers(1, 9)))
        lines = raw.replace(b"\r\n", b"\n").replace(b"\r", b"\n").split(b"\n")
        want = [i + 1 for i, line in enumerate(lines) if line.strip()]
        assert [n for n, _ in bighand._lines(path)] == want, raw
        offs, nums = bighand._line_offsets(path)
        assert nums.tolist() == want, raw
        with open(path, "rb") as f:
            got = [bighand._read_line(f, int(o)).strip() for o in offs]
        assert got == [lines[n - 1].strip() for n in want], raw


def test_fingerprint_sees_annotation_and_image_changes(tmp_path, rng):
    kp, depth = _frames(rng, 3)
    write_bighand(tmp_path, kp, depth, layout="single")
    base, first_two = BigHandReader(tmp_path).fingerprint(), BigHandReader(tmp_path).fingerprint(2)
    assert base == BigHandReader(tmp_path).fingerprint()
    assert list(base["annotation_sha256"]) == ["Training_Annotation.txt"]
    last = tmp_path / "images" / "image_D00000003.png"
    st = last.stat()
    os.utime(last, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert BigHandReader(tmp_path).fingerprint(2) == first_two  # frame 3 is not used
    touched = BigHandReader(tmp_path).fingerprint()
    assert touched["image_size_mtime"] != base["image_size_mtime"]
    assert touched["annotation_sha256"] == base["annotation_sha256"]


def test_synth_refuses_a_non_empty_out(tmp_path, capsys):
    from shadowmap.cli import main

    out = tmp_path / "hands"
    args = ["synth", "--out", str(out), "--subjects", "1", "--noise", "none"]
    assert main([*args, "--frames", "3"]) == 0
    ann = out / "Subject_0" / "annotation.txt"
    before = ann.read_bytes()
    assert main([*args, "--frames", "1", "--seed", "1"]) == 2
    err = capsys.readouterr().err
    assert f"{out} is not empty" in err and "--overwrite" in err
    assert ann.read_bytes() == before and len(BigHandReader(out)) == 3
    assert main([*args, "--frames", "1", "--seed", "1", "--overwrite"]) == 0
    assert ann.read_bytes() != before
    assert sorted(p.name for p in (out / "Subject_0").iterdir()) == [
        "annotation.txt",
        "image_D00000001.png",
    ]
    (out / "Subject_0" / "notes.txt").write_text("mine")
    assert main([*args, "--frames", "1", "--overwrite"]) == 2
    assert "Subject_0/notes.txt" in capsys.readouterr().err
    assert (out / "Subject_0" / "notes.txt").read_text() == "mine"


# -- per-sequence layout: full_annotation/Subject_<k>/<seq>_<x>.txt, images in Subject_<k>/<seq>/
SEQUENCES = [  # (subject, annotation stem, image folder, frames)
    (1, "1 75_loc_shift_made_by_qi_20180112_v2", "1 75", 2),
    (1, "76 150_loc_shift_made_by_qi_20180112_v2", "76 150", 1),
    (2, "1 75_loc_shift_made_by_qi_20180112_v2", "1 75", 1),
]


def write_per_sequence(root: Path, rng) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """A small per-sequence BigHand tree; (subject, keypoints, depth) in annotation order.
    Image names repeat across sequences, so a wrong folder shows."""
    out = []
    for subject, stem, seq, n in SEQUENCES:
        ann = root / "full_annotation" / f"Subject_{subject}" / f"{stem}.txt"
        imgs = root / f"Subject_{subject}" / seq
        ann.parent.mkdir(parents=True, exist_ok=True)
        imgs.mkdir(parents=True, exist_ok=True)
        kp, depth = _frames(rng, n)
        for i in range(n):
            name = f"image_D{i + 1:08d}.png"
            assert cv2.imwrite(str(imgs / name), depth[i])
            _write_line(ann, name, kp[i].ravel())
            out.append((subject, kp[i], depth[i]))
    (root / "README.txt").write_text("BigHand2.2M, per-sequence copy\n")  # not an annotation
    return out


def test_per_sequence_layout(tmp_path, rng):
    truth = write_per_sequence(tmp_path, rng)
    reader = BigHandReader(tmp_path)
    assert [p.relative_to(tmp_path).parts[0] for p in reader.files] == ["full_annotation"] * 3
    frames = list(reader)
    assert len(frames) == len(reader) == len(truth)
    for fr, (subject, kp, depth) in zip(frames, truth, strict=True):
        assert fr.subject == subject
        np.testing.assert_allclose(fr.keypoints, kp, atol=1e-4)
        np.testing.assert_array_equal(fr.depth(), depth)
    assert frames[2].image_path == tmp_path / "Subject_1" / "76 150" / "image_D00000001.png"
    for j in range(len(frames)):  # the index agrees with the iterator
        assert reader[j].source == frames[j].source
        assert reader[j].image_path == frames[j].image_path
    # The same from the annotation folder, one file, or without image checks.
    assert [f.image_path for f in BigHandReader(tmp_path / "full_annotation")] == [
        f.image_path for f in frames
    ]
    one = BigHandReader(reader.files[2])
    assert [(f.subject, f.image_path) for f in one] == [(2, frames[3].image_path)]
    assert [f.image_path for f in BigHandReader(tmp_path, check_images=False)] == [
        f.image_path for f in frames
    ]
    fp = reader.fingerprint()
    assert set(fp["image_size_mtime"]) == {r.relative_to(tmp_path).as_posix() for r in reader.files}


def test_per_sequence_layout_keeps_the_checks(tmp_path, rng):
    write_per_sequence(tmp_path, rng)
    seq = tmp_path / "Subject_1" / "1 75"
    (seq / "image_D00000002.png").unlink()
    ann = tmp_path / "full_annotation" / "Subject_1" / f"{SEQUENCES[0][1]}.txt"
    with pytest.raises(BigHandFormatError, match=r"1 75_loc.*\.txt:2: missing depth image"):
        list(BigHandReader(tmp_path))
    cv2.imwrite(str(seq / "image_D00000002.png"), np.zeros((480, 640), np.uint8))
    with pytest.raises(BigHandFormatError, match="8-bit"):
        list(BigHandReader(ann).iter_with_depth())
    _write_line(ann, "../../x.png", np.full(63, 300.0))
    reader = BigHandReader(ann, errors="skip")
    assert len(list(reader)) == 2 and reader.skipped == 1
    assert "leaves the dataset folder" in reader.problems[0]


def test_sequence_image_dirs(tmp_path):
    from shadowmap.data.bighand import sequence_image_dirs

    ann = tmp_path / "full_annotation" / "Subject_3" / "a_b_c.txt"
    ann.parent.mkdir(parents=True)
    ann.touch()
    assert sequence_image_dirs(ann) == []  # no such folder: the other layouts
    (tmp_path / "Subject_3" / "a").mkdir(parents=True)
    (tmp_path / "Subject_3" / "a_b").mkdir()
    (ann.parent / "a").mkdir()  # beside the file, looked at after the mirror
    assert sequence_image_dirs(ann) == [tmp_path / "Subject_3" / "a_b", ann.parent / "a"]
    assert BigHandReader(ann, check_images=False)._bases(0)[0] == str(
        tmp_path / "Subject_3" / "a_b"
    )
