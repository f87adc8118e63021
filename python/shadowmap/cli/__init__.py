"""The ``shadowmap`` command. Each verb is a module here with ``add_parser``."""

from __future__ import annotations

import argparse
import importlib
import sys

# Verb modules in help order; each defines add_parser(subparsers) that sets
# ``func`` (called with the parsed args, returns an exit code).
VERBS = (
    "demo",
    "info",
    "render",
    "synth",
    "build_dataset",
    "train",
    "evaluate",
    "study",
    "export",
    "teleop",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="shadowmap", description=__doc__)
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for verb in VERBS:
        try:
            module = importlib.import_module(f"{__name__}.{verb}")
        except ModuleNotFoundError as e:
            if e.name == f"{__name__}.{verb}":
                continue  # verb not part of this build
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
