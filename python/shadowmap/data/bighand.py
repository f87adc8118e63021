"""BigHand2.2M: joint order, a lazy annotation reader and a writer for the same layout.

An annotation file has one frame per line: an image name, then 63 floats (21
joints x xyz, mm, depth-camera frame), whitespace separated. Depth images are
16-bit PNGs in mm beside the file (or in ``images/``), 0 = no data.

Layouts the writer produces (the reader reads both, and any other name):
- ``"subjects"``: ``Subject_<k>/annotation.txt`` with its images beside it;
  the subject id comes from the folder name.
- ``"single"`` (HANDS2017): ``Training_Annotation.txt`` and ``images/``; no subject ids.

The reader also reads the per-sequence layout of some BigHand copies: one file
per sequence, ``full_annotation/Subject_<k>/<seq>_<anything>.txt`` (names may
hold spaces: ``"1 75_loc_shift_made_by_qi_20180112_v2.txt"``), its images in
``Subject_<k>/<seq>/`` beside ``full_annotation/`` (``Subject_1/1 75/``); see
:func:`sequence_image_dirs`.
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
import struct
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import spec
from ..vision import BIGHAND_INTRINSICS, Intrinsics

#: BigHand2.2M joint order: ``shadowmap.spec.BIGHAND_JOINTS``, kept here by name.
BIGHAND_JOINTS: tuple[str, ...] = spec.BIGHAND_JOINTS

_TOKENS = 1 + 3 * len(BIGHAND_JOINTS)
_SUBJECT = re.compile(r"subject[_\s-]*(\d+)", re.IGNORECASE)


class BigHandFormatError(ValueError):
    """Malformed BigHand input; the message names the file and line."""


@dataclass(frozen=True)
class BigHandFrame:
    """One annotated frame. ``keypoints``: (21, 3) mm, camera frame, BigHand order."""

    name: str
    keypoints: NDArray[np.float64]
    image_path: Path
    subject: int | None
    source: tuple[str, int]  # (annotation file, 1-based line)
    intrinsics: Intrinsics = field(default=BIGHAND_INTRINSICS, repr=False)

    def depth(self) -> NDArray[np.uint16]:
        """The (H, W) uint16 depth image in mm; rejects 8-bit or wrong-size PNGs."""
        return read_depth_png(self.image_path, self.intrinsics, where=_where(*self.source))


def _where(path: str, line: int) -> str:
    return f"{path}:{line}"


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOUR = {0: "grey", 2: "RGB", 3: "palette", 4: "grey+alpha", 6: "RGBA"}


def png_header(path: str | os.PathLike[str]) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from a PNG's IHDR, without decoding."""
    with open(path, "rb") as f:
        head = f.read(26)
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise BigHandFormatError(f"{path}: not a PNG file (no PNG signature and IHDR header)")
    width, height, bits, colour = struct.unpack(">IIBB", head[16:26])
    return width, height, bits, colour


def read_depth_png(
    path: str | os.PathLike[str], intr: Intrinsics = BIGHAND_INTRINSICS, where: str = ""
) -> NDArray[np.uint16]:
    """A 16-bit depth PNG of the intrinsics' size, else :class:`BigHandFormatError`.

    The header is checked before decoding: a small file can declare a huge
    image (20000x20000 decodes to 2.4 GB).
    """
    at = f"{where}: " if where else ""
    try:
        width, height, bits, colour = png_header(path)
    except OSError as e:
        raise BigHandFormatError(f"{at}cannot read depth image {path} ({e})") from None
    except BigHandFormatError as e:
        raise BigHandFormatError(f"{at}{e}") from None
    if bits != 16 or colour != 0:
        raise BigHandFormatError(
            f"{at}{path}: expected a single-channel 16-bit PNG (depth in mm), got "
            f"{bits}-bit {_COLOUR.get(colour, f'colour type {colour}')}"
        )
    if (width, height) != (intr.width, intr.height):
        raise BigHandFormatError(
            f"{at}{path}: expected {intr.width}x{intr.height}, got {width}x{height}"
        )
    img = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise BigHandFormatError(f"{at}cannot read depth image {path}")
    if img.dtype != np.uint16 or img.shape != (intr.height, intr.width):  # defensive
        raise BigHandFormatError(f"{at}{path}: decoded as {img.dtype} {img.shape}")
    return img


def subject_of(path: str | os.PathLike[str]) -> int | None:
    """Subject id from the nearest path component naming one (``Subject_3``), else None."""
    for part in reversed(Path(path).parts):
        m = _SUBJECT.search(part)
        if m:
            return int(m.group(1))
    return None


def find_annotation_files(root: str | os.PathLike[str]) -> list[Path]:
    """A file itself; under a folder, the ``*.txt`` whose name says "annotation",
    else those in a folder whose name does (``full_annotation/Subject_1/1 75_....txt``),
    else every ``*.txt``; sorted by path."""
    root = Path(root)
    if root.is_file():
        return [root]
    if not root.is_dir():
        raise FileNotFoundError(f"BigHand: {root} is neither an annotation file nor a folder")
    txt = sorted(p for p in root.rglob("*.txt") if p.is_file())
    named = [p for p in txt if "annotation" in p.name.lower()]
    under = [
        p for p in txt if any("annotation" in d.lower() for d in p.relative_to(root).parts[:-1])
    ]
    files = named or under or txt
    if not files:
        raise FileNotFoundError(f"BigHand: no annotation .txt files under {root}")
    return files


def is_annotation_file(path: str | os.PathLike[str]) -> bool:
    """Whether a file's first non-blank line reads as an annotation line (a name, then
    63 numbers); a cheap sniff of its first 64 KiB, not a validation."""
    try:
        with open(path, "rb") as f:
            head = f.read(1 << 16)
    except OSError:
        return False
    lines = _EOL.split(head)
    if len(head) == 1 << 16:
        lines.pop()  # cut at the end of the sniff
    for line in lines:
        tok = line.decode("utf-8", "replace").split()
        if tok:
            return len(tok) == _TOKENS and all(_is_float(t) for t in tok[1:])
    return False


def sequence_image_dirs(annotation: str | os.PathLike[str]) -> list[Path]:
    """Image folders of the per-sequence layout for one annotation file, most likely first.

    ``<seq>`` is the file's stem or its longest prefix ending before a ``_``
    that names an existing folder (``"1 75_loc_shift_v2.txt"`` -> ``"1 75"``),
    looked for beside the file and, for a file below a folder whose name says
    "annotation", in the same place below that folder's parent:
    ``R/full_annotation/Subject_1/1 75_x.txt`` -> ``R/Subject_1/1 75/``. Empty
    when there is none (the other layouts).
    """
    ann = Path(os.path.abspath(annotation))
    mirrors = []
    for up in [ann.parent, *ann.parent.parents][:4]:
        if "annotation" in up.name.lower():
            mirrors.append(up.parent / ann.parent.relative_to(up))
    mirrors.append(ann.parent)
    stem = ann.stem
    cuts = [len(stem)] + [i for i in range(len(stem) - 1, 0, -1) if stem[i] == "_"]
    found: list[Path] = []
    for m in mirrors:
        for c in cuts:
            d = m / stem[:c]
            if stem[:c].strip() and d.is_dir() and d not in found:
                found.append(d)
                break
    return found


# One line rule for the index and the iterator: a line ends at "\n", "\r\n" or
# a lone "\r"; a line of whitespace only is skipped (but counted).
_BLOCK = 1 << 24
_EOL = re.compile(rb"[\r\n]")


def _blocks(path: Path) -> Iterator[bytes]:
    """The file in blocks, CR line ends turned into LF at the same offsets."""
    with open(path, "rb") as f:
        while block := f.read(_BLOCK):
            while block.endswith(b"\r") and (extra := f.read(1)):
                block += extra  # "\r\n" split across blocks
            yield block.replace(b"\r\n", b" \n").replace(b"\r", b"\n") if b"\r" in block else block


def _lines(path: Path) -> Iterator[tuple[int, bytes]]:
    """(1-based line number, bytes) of every non-blank line, streaming."""
    carry, lineno = b"", 0
    for block in _blocks(path):
        parts = (carry + block).split(b"\n")
        carry = parts.pop()
        for part in parts:
            lineno += 1
            if part.strip():
                yield lineno, part
    if carry.strip():
        yield lineno + 1, carry


def _line_offsets(path: Path) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Byte offset and line number of every non-blank line (the rule of :func:`_lines`),
    vectorised per block (annotation files reach ~1 GB)."""
    offs, nums, base, lineno = [], [], 0, 0
    start, inked = 0, False  # the line still open at the end of the last block
    for block in _blocks(path):
        a = np.frombuffer(block, np.uint8)
        nl = np.flatnonzero(a == 10)
        seg = np.concatenate([[0], nl + 1])
        seg = seg[seg < len(a)]
        ink = np.logical_or.reduceat(a > 32, seg)
        for j in np.flatnonzero(~ink):  # only bytes <= 32: rare, decide exactly
            ink[j] = bool(block[seg[j] : seg[j + 1] if j + 1 < len(seg) else None].strip())
        ink[0] |= inked
        starts = base + seg
        starts[0] = start
        closed = len(nl)  # segments ended by a newline in this block
        keep = np.flatnonzero(ink[:closed])
        offs.append(starts[keep])
        nums.append(lineno + 1 + keep)
        lineno += closed
        if closed < len(seg):
            start, inked = int(starts[-1]), bool(ink[-1])
        else:
            start, inked = base + len(a), False
        base += len(a)
    if inked:
        offs.append(np.array([start]))
        nums.append(np.array([lineno + 1]))
    none = np.zeros(0, np.int64)
    return np.concatenate([none, *offs]), np.concatenate([none, *nums])


def _read_line(f, offset: int) -> bytes:
    """The line starting at ``offset`` up to its line end."""
    f.seek(offset)
    buf = b""
    while part := f.read(4096):
        buf += part
        m = _EOL.search(buf)
        if m:
            return buf[: m.start()]
    return buf


class BigHandReader:
    """Lazy reader over one or more annotation files.

    ``source``: an annotation file, a folder (see :func:`find_annotation_files`)
    or a list of files. Images resolve against ``image_dir`` if given, else the
    sequence folder of the per-sequence layout (:func:`sequence_image_dirs`),
    the annotation file's folder, then its ``images/``. ``errors="raise"`` stops at
    the first malformed line or missing image with file and line;
    ``errors="skip"`` skips them and counts (``skipped``, ``summary()``).
    Iterating streams the files; ``len()`` and indexing build a line index once.
    """

    def __init__(
        self,
        source: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
        intrinsics: Intrinsics = BIGHAND_INTRINSICS,
        image_dir: str | os.PathLike[str] | None = None,
        errors: str = "raise",
        check_images: bool = True,
        max_reported: int = 100,
    ) -> None:
        if errors not in ("raise", "skip"):
            raise ValueError(f"errors must be 'raise' or 'skip', got {errors!r}")
        if isinstance(source, str | os.PathLike) and Path(source).is_dir():
            self.files = find_annotation_files(source)
            rel = [p.relative_to(source) for p in self.files]
        else:
            paths = [source] if isinstance(source, str | os.PathLike) else source
            self.files = [Path(p) for p in paths]
            missing = [str(p) for p in self.files if not p.is_file()]
            if missing:
                raise FileNotFoundError(f"BigHand: annotation files not found: {missing}")
            rel = [Path(p.parent.name) / p.name for p in self.files]
        # Subject ids from folder/file names below the source (Subject_3/...).
        self.file_subjects = [subject_of(r) for r in rel]
        self.file_labels = [r.as_posix() for r in rel]
        self.intrinsics = intrinsics
        self.image_dir = Path(image_dir) if image_dir is not None else None
        self.errors = errors
        self.check_images = check_images
        self.max_reported = max_reported
        self.skipped = 0
        self.problems: list[str] = []  # the first max_reported skip reasons
        self._index: list[tuple[NDArray[np.int64], NDArray[np.int64]]] | None = None
        self._cum: NDArray[np.int64] | None = None
        self._base_hit: dict[int, int] = {}
        self._base_dirs: dict[int, list[str]] = {}

    # -- parsing ------------------------------------------------------------
    def _bases(self, k: int) -> list[str]:
        if k not in self._base_dirs:
            ann = self.files[k]
            dirs = (
                [*sequence_image_dirs(ann), ann.parent, ann.parent / "images"]
                if self.image_dir is None
                else [self.image_dir]
            )
            self._base_dirs[k] = [str(d) for d in dirs]
        return self._base_dirs[k]

    def _resolve(self, k: int, name: str) -> Path:
        bases = self._bases(k)
        if not self.check_images:
            return Path(os.path.join(bases[0], name))
        # The folder that held the previous image first: one stat per frame.
        hit = self._base_hit.get(k, 0)
        for i in [hit] + [j for j in range(len(bases)) if j != hit]:
            p = os.path.join(bases[i], name)
            if os.path.isfile(p):
                self._base_hit[k] = i
                return Path(p)
        return Path(os.path.join(bases[0], name))

    def _parse(self, k: int, lineno: int, text: str) -> BigHandFrame:
        ann = self.files[k]
        where = _where(str(ann), lineno)
        tok = text.split()
        if len(tok) != _TOKENS:
            raise BigHandFormatError(
                f"{where}: expected {_TOKENS} tokens (image name + 63 floats), got {len(tok)}"
            )
        try:
            vals = np.array(tok[1:], dtype=np.float64)
        except ValueError:
            bad = next(t for t in tok[1:] if not _is_float(t))
            raise BigHandFormatError(f"{where}: non-numeric value {bad!r}") from None
        if not np.isfinite(vals).all():
            raise BigHandFormatError(f"{where}: non-finite coordinate")
        kp = vals.reshape(len(BIGHAND_JOINTS), 3)
        if (kp[:, 2] <= 0).any():
            j = BIGHAND_JOINTS[int(np.argmax(kp[:, 2] <= 0))]
            raise BigHandFormatError(f"{where}: joint {j} has non-positive depth (mm expected)")
        if os.path.isabs(tok[0]) or ".." in Path(tok[0]).parts:
            raise BigHandFormatError(
                f"{where}: image name {tok[0]!r} leaves the dataset folder (absolute or '..')"
            )
        img = self._resolve(k, tok[0])
        if self.check_images and not img.is_file():
            raise BigHandFormatError(f"{where}: missing depth image {img}")
        subject = subject_of(Path(tok[0]).parent) if "/" in tok[0] else None
        if subject is None:
            subject = self.file_subjects[k]
        return BigHandFrame(tok[0], kp, img, subject, (str(ann), lineno), self.intrinsics)

    def _skip(self, e: BigHandFormatError) -> None:
        if self.errors == "raise":
            raise e
        self.skipped += 1
        if len(self.problems) < self.max_reported:
            self.problems.append(str(e))

    # -- access ---------------------------------------------------------------
    def entries(self) -> Iterator[BigHandFrame | BigHandFormatError]:
        """Every non-blank line in order (the index's), as its frame or the error that
        refuses it; never raises those nor counts them (a player reports them in place)."""
        for k, ann in enumerate(self.files):
            for lineno, raw in _lines(ann):
                try:
                    yield self._parse(k, lineno, raw.decode("utf-8", "replace"))
                except BigHandFormatError as e:
                    yield e

    def __iter__(self) -> Iterator[BigHandFrame]:
        for fr in self.entries():
            if isinstance(fr, BigHandFormatError):
                self._skip(fr)
            else:
                yield fr

    def iter_with_depth(self) -> Iterator[tuple[BigHandFrame, NDArray[np.uint16]]]:
        """Frames with their validated depth; bad images follow ``errors``."""
        for fr in self:
            try:
                yield fr, fr.depth()
            except BigHandFormatError as e:
                self._skip(e)

    def _build_index(self) -> None:
        if self._index is None:
            self._index = [_line_offsets(p) for p in self.files]
            self._cum = np.cumsum([0] + [len(o) for o, _ in self._index])

    def __len__(self) -> int:
        """Non-empty lines (malformed ones included: they are found when read)."""
        self._build_index()
        assert self._cum is not None
        return int(self._cum[-1])

    def __getitem__(self, i: int) -> BigHandFrame:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"BigHand frame {i} out of range ({n} frames)")
        i %= n
        assert self._index is not None and self._cum is not None
        k = int(np.searchsorted(self._cum, i, side="right") - 1)
        offs, lines = self._index[k]
        j = int(i - self._cum[k])
        with open(self.files[k], "rb") as f:
            raw = _read_line(f, int(offs[j]))
        return self._parse(k, int(lines[j]), raw.decode("utf-8", "replace"))

    def fingerprint(self, frames: int | None = None) -> dict[str, dict[str, str]]:
        """What the first ``frames`` frames (default all) depend on, cheaply:
        per annotation file, the sha256 of its bytes and a digest of the name,
        size and mtime of each image of its frames among them. Hashing the
        images themselves (~1.3 TB for 2.2M frames) would take hours; a stat is
        microseconds, so an image rewritten in place with the same size and
        mtime is the one change this does not see."""
        left = len(self) if frames is None else int(frames)
        labels = self.file_labels
        if len(set(labels)) < len(labels):
            labels = [str(p) for p in self.files]
        annotations, images = {}, {}
        for k, ann in enumerate(self.files):
            h = hashlib.sha256()
            with open(ann, "rb") as f:
                while block := f.read(_BLOCK):
                    h.update(block)
            g = hashlib.sha256()
            for _, raw in _lines(ann):  # the index's frames, in its order
                if left <= 0:
                    break
                left -= 1
                tok = raw.decode("utf-8", "replace").split(None, 1)
                name = tok[0] if tok else ""
                g.update(f"{name}\t{self._stat_image(k, name) if name else ''}\n".encode())
            annotations[labels[k]] = h.hexdigest()[:16]
            images[labels[k]] = g.hexdigest()[:16]
        return {"annotation_sha256": annotations, "image_size_mtime": images}

    def _stat_image(self, k: int, name: str) -> str:
        if os.path.isabs(name) or ".." in Path(name).parts:
            return "outside"  # refused when the frame is read
        bases = self._bases(k)
        hit = self._base_hit.get(k, 0)
        for i in [hit] + [j for j in range(len(bases)) if j != hit]:
            try:
                st = os.stat(os.path.join(bases[i], name))
            except OSError:
                continue
            if stat.S_ISREG(st.st_mode):
                self._base_hit[k] = i
                return f"{st.st_size} {st.st_mtime_ns}"
        return "missing"

    def summary(self) -> str:
        head = f"BigHand: {self.skipped} line(s)/image(s) skipped"
        return "\n".join([head, *self.problems])


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def format_line(name: str, keypoints: ArrayLike) -> str:
    """One annotation line: the name then 63 values in mm (4 decimals)."""
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.shape != (len(BIGHAND_JOINTS), 3):
        raise ValueError(f"keypoints: expected shape (21, 3), got {kp.shape}")
    if not np.isfinite(kp).all():
        raise ValueError(f"keypoints for {name}: non-finite values")
    return name + "\t" + "\t".join(f"{v:.4f}" for v in kp.ravel())


class BigHandWriter:
    """Writes frames in a BigHand layout (see the module doc). Use as a context manager."""

    def __init__(
        self,
        root: str | os.PathLike[str],
        layout: str = "subjects",
        intrinsics: Intrinsics = BIGHAND_INTRINSICS,
    ) -> None:
        if layout not in ("subjects", "single"):
            raise ValueError(f"layout must be 'subjects' or 'single', got {layout!r}")
        self.root = Path(root)
        self.layout = layout
        self.intrinsics = intrinsics
        self._files: dict[int | None, tuple[object, Path, int]] = {}

    def _target(self, subject: int | None) -> tuple[object, Path, int]:
        key = subject if self.layout == "subjects" else None
        if key not in self._files:
            if self.layout == "subjects":
                if subject is None or subject < 0:
                    raise ValueError("layout 'subjects' needs a non-negative subject id per frame")
                folder = self.root / f"Subject_{subject}"
                ann, imgs = folder / "annotation.txt", folder
            else:
                ann, imgs = self.root / "Training_Annotation.txt", self.root / "images"
            imgs.mkdir(parents=True, exist_ok=True)
            self._files[key] = (open(ann, "w", encoding="utf-8"), imgs, 0)
        return self._files[key]

    def add(self, keypoints: ArrayLike, depth: ArrayLike, subject: int | None = None) -> Path:
        """Writes one frame (keypoints (21, 3) mm; depth (H, W) uint16 mm); returns the PNG path."""
        d = np.asarray(depth)
        intr = self.intrinsics
        if d.dtype != np.uint16 or d.shape != (intr.height, intr.width):
            raise ValueError(
                f"depth: expected uint16 ({intr.height}, {intr.width}) in mm, "
                f"got {d.dtype} {d.shape}"
            )
        f, imgs, count = self._target(subject)
        key = subject if self.layout == "subjects" else None
        name = f"image_D{count + 1:08d}.png"
        line = format_line(name, keypoints)
        path = imgs / name
        if not cv2.imwrite(str(path), d):
            raise OSError(f"cannot write {path}")
        f.write(line + "\n")  # type: ignore[attr-defined]
        self._files[key] = (f, imgs, count + 1)
        return path

    def close(self) -> None:
        for f, _, _ in self._files.values():
            f.close()  # type: ignore[attr-defined]
        self._files.clear()

    def __enter__(self) -> BigHandWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_bighand(
    root: str | os.PathLike[str],
    keypoints: ArrayLike,
    depths: Iterable[ArrayLike],
    subjects: Iterable[int | None] | None = None,
    layout: str = "subjects",
    intrinsics: Intrinsics = BIGHAND_INTRINSICS,
) -> Path:
    """Writes (N, 21, 3) keypoints and N depth images; returns ``root``."""
    kp = np.asarray(keypoints, dtype=np.float64)
    if kp.ndim != 3:
        raise ValueError(f"keypoints: expected (N, 21, 3), got {kp.shape}")
    subs = (
        list(subjects) if subjects is not None else [0 if layout == "subjects" else None] * len(kp)
    )
    deps = list(depths)
    if not len(deps) == len(subs) == len(kp):
        raise ValueError(f"{len(kp)} keypoint sets, {len(deps)} depths, {len(subs)} subjects")
    with BigHandWriter(root, layout, intrinsics) as w:
        for k, d, s in zip(kp, deps, subs, strict=True):
            w.add(k, d, s)
    return Path(root)


__all__ = [
    "BIGHAND_INTRINSICS",
    "BIGHAND_JOINTS",
    "BigHandFormatError",
    "BigHandFrame",
    "BigHandReader",
    "BigHandWriter",
    "find_annotation_files",
    "is_annotation_file",
    "read_depth_png",
    "sequence_image_dirs",
    "subject_of",
    "write_bighand",
]
