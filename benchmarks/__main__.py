"""``python -m benchmarks``: measure and print (or write) docs/performance.md."""

from __future__ import annotations

import argparse
import sys

from appedit_viz.core.errors import InputError
from benchmarks.runs import run_bench


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description="benchmark against the paper's plain algorithm")
    parser.add_argument("--sizes", nargs="*", help="demo datasets or sample counts")
    parser.add_argument("--large", action="store_true", help="include the 495k-sample dataset")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", help="write the table (markdown) here, e.g. docs/performance.md")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    try:
        return run_bench(args.sizes, args.repeats, args.out, args.large, args.quiet)
    except InputError as err:
        print(f"python -m benchmarks: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
