"""`lbg-net experiment CONFIG [--out DIR]`: run a simulated user study."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("experiment", help="run a simulated user study (ch2, ch3, ch4) and print its tables")
    p.add_argument("config", help="study YAML (see configs/experiments/)")
    p.add_argument("--out", default=None, help="results folder (default: results/<config name>)")
    p.add_argument("--quiet", action="store_true", help="no per-trial progress")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from lbg_net.errors import LbgError
    from lbg_net.study.runner import run_study

    try:
        _, table, out = run_study(args.config, args.out, quiet=args.quiet)
    except LbgError as exc:
        print(f"lbg-net experiment: {exc}", file=sys.stderr)
        return 2
    print(table)
    print(f"\nresults in {out}/ (trials.csv, table.txt, config.yaml, *.png)")
    return 0
