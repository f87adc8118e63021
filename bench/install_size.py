"""Installed size of each install combination, from an environment that has them all.

    .venv/bin/python bench/install_size.py            # the README's table
    .venv/bin/python bench/install_size.py -v         # and each distribution's size

Reads shadowmap's requirements from pyproject.toml, resolves them transitively
through the installed distributions' metadata (``importlib.metadata``:
``Requires-Dist`` with its markers, extras followed), and sums the bytes of
every file each distribution recorded (its RECORD). Nothing is downloaded: the
figures are those of the versions installed here, on this platform (pip's cache
and shadowmap itself are not counted). Python's own standard library is not
counted either.
"""

from __future__ import annotations

import argparse
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
COMBOS = {
    "shadowmap": (),
    "shadowmap[teleop]": ("teleop",),
    "shadowmap[train]": ("train",),
    "shadowmap[train,teleop]": ("train", "teleop"),
    "shadowmap[distributed]": ("distributed",),
    "shadowmap[video]": ("video",),
}


def dist_size(dist: metadata.Distribution) -> int:
    total = 0
    for f in dist.files or ():
        p = Path(dist.locate_file(f))
        if p.is_file():
            total += p.stat().st_size
    return total


def closure(reqs: list[Requirement]) -> dict[str, metadata.Distribution]:
    """Every installed distribution the requirements pull in (not shadowmap itself)."""
    found: dict[str, metadata.Distribution] = {}
    todo = [(r, "") for r in reqs]
    seen: set[tuple[str, str]] = set()
    while todo:
        req, via_extra = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": via_extra}):
            continue
        name = canonicalize_name(req.name)
        for extra in sorted(req.extras) or [""]:
            if (name, extra) in seen:
                continue
            seen.add((name, extra))
            try:
                dist = metadata.distribution(name)
            except metadata.PackageNotFoundError:
                print(f"warning: {name} is not installed here; not counted")
                continue
            found[name] = dist
            for text in dist.requires or ():
                sub = Requirement(text)
                if sub.marker is None or sub.marker.evaluate({"extra": extra}):
                    todo.append((Requirement(str(sub).split(";")[0]), ""))
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    base = [Requirement(r) for r in project["dependencies"]]
    print(f"{'install':<26} {'MB':>8}  distributions")
    everything = sorted(Requirement(extras["all"][0]).extras)  # all = ["shadowmap[...]"]
    for label, names in {**COMBOS, "shadowmap[all]": tuple(everything)}.items():
        reqs = list(base)
        for e in names:
            reqs += [Requirement(r) for r in extras[e] if not r.startswith("shadowmap")]
        dists = closure(reqs)
        _print(label, dists, args.verbose)
    # the base install before the split (0.1.0 required torch)
    old = [*base, Requirement("torch>=2.2")]
    _print("before: base with torch", closure(old), args.verbose)


def _print(label: str, dists: dict[str, metadata.Distribution], verbose: bool) -> None:
    sizes = {n: dist_size(d) for n, d in dists.items()}
    print(f"{label:<26} {sum(sizes.values()) / 1e6:>8.1f}  {len(dists)}")
    if verbose:
        for n, s in sorted(sizes.items(), key=lambda kv: -kv[1])[:12]:
            print(f"    {n:<30} {s / 1e6:>8.1f}")


if __name__ == "__main__":
    main()
