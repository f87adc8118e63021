"""BigHand2.2M: joint order, a lazy annotation reader and a writer for the same layout.

An annotation file has one frame per line: an image name, then 63 floats (21
joints x xyz, mm, depth-camera frame), whitespace separated. Depth images are
16-bit PNGs in mm beside the file (or in ``images/``), 0 = no data.

Layouts the writer produces (the reader reads both, and any other name):
- ``"subjects"``: ``Subject_<k>/annotation.txt`` with its images beside it;
  the subject id comes from the folder name.
- ``"single"`` (HANDS2017): ``Training_Annotation.txt`` and ``images/``; no subject ids.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .camera import BIGHAND_INTRINSICS, Intrinsics

#: BigHand2.2M joint order (REFERENCE section 4); thumb MCP/PIP/DIP are
#: anatomically CMC/MCP/IP.
BIGHAND_JOINTS: tuple[str, ...] = (
    "Wrist", "TMCP", "IMCP", "MMCP", "RMCP", "PMCP",
    "TPIP", "TDIP", "TTIP", "IPIP", "IDIP", "ITIP",
    "MPIP", "MDIP", "MTIP", "RPIP", "RDIP", "RTIP",
    "PPIP", "PDIP", "PTIP",
)  # fmt: skip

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


def read_depth_png(
    path: str | os.PathLike[str], intr: Intrinsics = BIGHAND_INTRINSICS, where: str = ""
) -> NDArray[np.uint16]:
    """A 16-bit depth PNG of the intrinsics' size, else :class:`BigHandFormatError`."""
    at = f"{where}: " if where else ""
    img = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise BigHandFormatError(f"{at}cannot read depth image {path}")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise BigHandFormatError(
            f"{at}{path}: expected a single-channel 16-bit PNG (depth in mm), "
            f"got {img.dtype} with shape {img.shape}"
        )
    if img.shape != (intr.height, intr.width):
        raise BigHandFormatError(
            f"{at}{path}: expected {intr.width}x{intr.height}, got {img.shape[1]}x{img.shape[0]}"
        )
    return img


def subject_of(path: str | os.PathLike[str]) -> int | None:
    """Subject id from the nearest path component naming one (``Subject_3``), else None."""
    for part in reversed(Path(path).parts):
        m = _SUBJECT.search(part)
        if m:
            return int(m.group(1))
    return None


def find_annotation_files(root: str | os.PathLike[str]) -> list[Path]:
    """A file itself; under a folder, the ``*.txt`` naming "annotation", else every ``*.txt``."""
    root = Path(root)
    if root.is_file():
        return [root]
    if not root.is_dir():
        raise FileNotFoundError(f"BigHand: {root} is neither an annotation file nor a folder")
    txt = sorted(p for p in root.rglob("*.txt") if p.is_file())
    named = [p for p in txt if "annotation" in p.name.lower()]
    files = named or txt
    if not files:
        raise FileNotFoundError(f"BigHand: no annotation .txt files under {root}")
    return files


def _line_offsets(path: Path) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Byte offset and 1-based number of every non-empty line, scanning in blocks (~1 GB files)."""
    starts = [np.zeros(1, np.int64)]
    base = 0
    with open(path, "rb") as f:
        while block := f.read(1 << 24):
            nl = np.flatnonzero(np.frombuffer(block, np.uint8) == 10)
            starts.append(nl.astype(np.int64) + base + 1)
            base += len(block)
    offs = np.concatenate(starts)
    offs = offs[offs < base]
    ends = np.append(offs[1:], base)
    keep = ends - offs > 1  # drop blank lines (just "\n")
    return offs[keep], np.flatnonzero(keep).astype(np.int64) + 1


class BigHandReader:
    """Lazy reader over one or more annotation files.

    ``source``: an annotation file, a folder (see :func:`find_annotation_files`)
    or a list of files. Images resolve against ``image_dir`` if given, else the
    annotation file's folder, then its ``images/``. ``errors="raise"`` stops at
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
                [ann.parent, ann.parent / "images"] if self.image_dir is None else [self.image_dir]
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
    def __iter__(self) -> Iterator[BigHandFrame]:
        for k, ann in enumerate(self.files):
            with open(ann, encoding="utf-8", errors="replace") as f:
                for lineno, text in enumerate(f, 1):
                    if not text.strip():
                        continue
                    try:
                        yield self._parse(k, lineno, text)
                    except BigHandFormatError as e:
                        self._skip(e)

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
            f.seek(int(offs[j]))
            raw = f.readline()
        return self._parse(k, int(lines[j]), raw.decode("utf-8", "replace"))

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
    "read_depth_png",
    "subject_of",
    "write_bighand",
]
