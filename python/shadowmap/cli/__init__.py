"""The ``shadowmap`` command. Each verb is a module here with ``add_parser``.

Building the parser imports no heavy module (torch, onnxruntime, zarr): each
verb imports what it needs in its ``run``, so ``shadowmap --help`` is quick and
works on a light install; `need_extra` names the extra a verb is missing.

Errors: a user's mistake or the world's (a bad option, a missing or
unreadable file, a foreign dataset) prints ``shadowmap VERB: error: MESSAGE``
and exits 2 (usage, like argparse) or 1 (failure). Anything else is a bug and
keeps its traceback. ``--debug`` or ``SHADOWMAP_DEBUG=1`` shows every traceback.
"""

from __future__ import annotations

import argparse
import importlib
import linecache
import os
import sys
from pathlib import Path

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
    "average",
    "export",
    "teleop",
)


class UsageError(Exception):
    """A bad option value or combination: exit 2, like argparse's own errors."""


class CommandError(Exception):
    """A failure its message explains (often wrapping a library's error): exit 1."""


DESCRIPTION = """\
Vision-based teleoperation of the Shadow Dexterous Hand: build paired
human/robot depth datasets, train TeachNet on them, and drive the hand from a
depth camera with a trained (or the bundled) model.

New here? `shadowmap demo` runs the whole pipeline on synthetic data in about
ten minutes. `shadowmap VERB --help` describes each verb."""

EPILOG = """\
Verbs that need an optional extra say so: training, evaluation and export need
`pip install 'shadowmap[train]'`; teleop with an ONNX model needs
`shadowmap[teleop]`. Errors print one line; --debug (or SHADOWMAP_DEBUG=1)
shows the traceback."""


class _Version(argparse.Action):
    """``--version``: reads the version only when asked (the core is not loaded to build --help)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=argparse.SUPPRESS, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from shadowmap._core import __version__

        print(f"shadowmap {__version__}")
        parser.exit()


def need_extra(extra: str, *modules: str) -> None:
    """Import ``modules`` or fail with the extra to install (exit 1, no traceback)."""
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError as e:
            raise CommandError(
                f"this needs {name}, which is not installed ({e}); "
                f"install it with: pip install 'shadowmap[{extra}]'"
            ) from e


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="shadowmap",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    parser.add_argument("--debug", action="store_true", help="show tracebacks for every error")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for verb in VERBS:
        importlib.import_module(f"{__name__}.{verb}").add_parser(sub)
    for p in sub.choices.values():  # also after the verb; SUPPRESS keeps a leading --debug
        p.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks"
        )
    return parser


def main(argv: list[str] | None = None) -> int:
    debug = os.environ.get("SHADOWMAP_DEBUG", "") not in ("", "0")
    verb = "shadowmap"
    try:
        args = build_parser().parse_args(argv)
        verb = f"shadowmap {args.verb}"
        debug = debug or args.debug
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"{verb}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        code = exit_code(e)
        if debug or code is None:
            raise
        print(f"{verb}: error: {message(e)}", file=sys.stderr)
        return code


def exit_code(e: BaseException) -> int | None:
    """2 for usage errors, 1 for expected failures, None for a bug (show the traceback)."""
    from shadowmap import ShadowmapError
    from shadowmap.data.bighand import BigHandFormatError

    if isinstance(e, UsageError):
        return 2
    if isinstance(e, CommandError):
        return 1
    # Always about the input or the world: files, sockets, devices, the core's checks.
    if isinstance(e, (OSError, ShadowmapError, BigHandFormatError)) or _is_store_error(e):
        return 1
    # The project reports bad input with these, raised on purpose; the same types
    # from inside numpy, torch or a bare call are bugs.
    if isinstance(e, (ValueError, RuntimeError, ImportError)) and _raised_by_shadowmap(e):
        return 1
    return None


def _is_store_error(e: BaseException) -> bool:
    try:
        from shadowmap.dataset.store import StoreError
    except ImportError:  # dataset extras (zarr) not installed
        return False
    return isinstance(e, StoreError)


def _raised_by_shadowmap(e: BaseException) -> bool:
    """The innermost frame is a ``raise`` statement in a shadowmap module."""
    tb = e.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    module = tb.tb_frame.f_globals.get("__name__", "")
    if module != "shadowmap" and not module.startswith("shadowmap."):
        return False
    line = linecache.getline(tb.tb_frame.f_code.co_filename, tb.tb_lineno)
    return line.lstrip().startswith("raise")


def message(e: BaseException) -> str:
    if isinstance(e, OSError) and e.filename is not None and e.strerror:
        return f"{e.strerror}: {e.filename}"  # not "[Errno 2] ..."
    return str(e) or type(e).__name__


def need_file(path: str | Path | None, option: str) -> None:
    """A file option's path exists and is a file; the message names the option."""
    if path is not None and not Path(path).is_file():
        what = "is a folder, not a file" if Path(path).is_dir() else "no such file"
        raise FileNotFoundError(f"{option} {path}: {what}")


def need_dir(path: str | Path | None, option: str) -> None:
    """A folder option's path exists and is a folder."""
    if path is not None and not Path(path).is_dir():
        what = "is a file, not a folder" if Path(path).exists() else "no such folder"
        raise FileNotFoundError(f"{option} {path}: {what}")


def need_writable(path: str | Path, option: str) -> None:
    """An output path can be made: its nearest existing ancestor is a writable folder."""
    path = Path(path)
    base = next(p for p in (path, *path.parents) if p.exists() or p == Path(p.anchor))
    if base.exists() and not base.is_dir():
        raise NotADirectoryError(f"{option} {path}: {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise PermissionError(f"{option} {path}: {base} is not writable")


def roll_angles(text: str) -> list[float]:
    """``--rolls``: comma-separated camera rolls in degrees (``0,3,-3``)."""
    try:
        angles = [float(a) for a in text.split(",") if a.strip()]
    except ValueError:
        angles = []
    if not angles or not all(abs(a) <= 180 for a in angles):
        raise argparse.ArgumentTypeError(
            f"expected comma-separated angles in degrees within +-180 (e.g. 0,3,-3), got {text!r}"
        )
    return angles


ROLLS_HELP = (
    "average the model over these camera rolls of each crop, degrees (e.g. 0,3,-3: about 1 "
    "point more under 0.2 rad, about twice the inference time; docs/teachnet.md, 'Rolled copies')"
)
