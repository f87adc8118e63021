"""The CLI's start-up: wall time of ``python -m shadowmap --help`` (and other argv).

    PYTHONPATH=python python bench/bench_cli.py                 # --help, median of 5
    PYTHONPATH=python python bench/bench_cli.py --runs 7 -- train --help

Each run is a fresh interpreter, so this is what a user waits for: Python's
start-up, importing ``shadowmap.cli`` and the verbs' parsers, printing help.
Also lists the heavy modules (torch, onnxruntime, zarr, matplotlib) that the
command imported, which should be none for ``--help``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

HEAVY = ("torch", "onnxruntime", "zarr", "matplotlib", "cv2")

PROBE = """
import sys, runpy
sys.argv = ["shadowmap", *sys.argv[1:]]
try:
    runpy.run_module("shadowmap", run_name="__main__")
except SystemExit:
    pass
print("HEAVY", *[m for m in {heavy!r} if m in sys.modules], file=sys.stderr)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("argv", nargs="*", default=["--help"], help="shadowmap's arguments")
    args = ap.parse_args()
    argv = args.argv or ["--help"]
    cmd = [sys.executable, "-m", "shadowmap", *argv]
    times = []
    for _ in range(args.runs):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t)
    probe = subprocess.run(
        [sys.executable, "-c", PROBE.format(heavy=HEAVY), *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        check=True,
    )
    heavy = probe.stderr.strip().splitlines()[-1].split()[1:]
    print(
        f"python -m shadowmap {' '.join(argv)}: median {statistics.median(times):.3f} s "
        f"(min {min(times):.3f}, max {max(times):.3f}, {args.runs} runs); "
        f"heavy modules imported: {', '.join(heavy) or 'none'}"
    )


if __name__ == "__main__":
    main()
