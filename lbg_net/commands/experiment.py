"""`lbg-net experiment CONFIG [--out DIR] [--compare DIR] [--export DIR]`: run a simulated user study.

Writes the results folder (tables as text, Markdown and CSV, charts, trials.csv,
manifest.json; see :mod:`lbg_net.study.runner`).  ``--compare`` checks the fresh
tables byte for byte against a committed results folder (exit 1 on a
difference); ``--export`` copies the comparable files to a folder to commit.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("experiment", help="run a simulated user study (ch2, ch3, ch4) and print its tables")
    p.add_argument("config", help="study YAML (see configs/experiments/)")
    p.add_argument("--out", default=None, help="results folder (default: results/<config name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no per-trial lines")
    p.add_argument("--verbose", action="store_true",
                   help="a line per trial instead of the progress bar (studies without a bar always print lines)")
    p.add_argument("--compare", default=None, metavar="DIR",
                   help="committed results folder to compare the fresh tables with (exit 1 if they differ)")
    p.add_argument("--export", default=None, metavar="DIR",
                   help="copy manifest, tables, CSVs and charts (not models) to DIR, e.g. docs/results/<name>")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="run the trials in N processes, the same results (chapter 3; 0: one per CPU)")
    p.set_defaults(func=main)


def main(args) -> int:
    import os
    import sys

    from lbg_net.errors import LbgError
    from lbg_net.study.runner import compare_results, export_results, run_study

    if args.workers < 0:
        print(f"lbg-net experiment: --workers must be >= 0 (got {args.workers})", file=sys.stderr)
        return 2
    workers = args.workers or (os.cpu_count() or 1)
    try:
        from lbg_net.commands.progress import bar

        plain = args.quiet or args.verbose  # no bar: nothing, or the per-trial lines
        with bar(desc="trials", unit="trial", quiet=plain) as progress:
            _, table, out = run_study(args.config, args.out, quiet=args.quiet,
                                      progress=None if plain else progress.report, workers=workers)
        print(table)
        print(f"\nresults in {out}/ (table.md, table.txt, *.csv, trials.csv, *.png, manifest.json)")
        if args.export:
            copied = export_results(out, args.export)
            print(f"exported {len(copied)} files to {args.export}/")
        if args.compare:
            diffs = compare_results(out, args.compare)
            if diffs:
                print(f"lbg-net experiment: {len(diffs)} difference(s) from {args.compare}:",
                      file=sys.stderr)
                for d in diffs:
                    print(f"  {d}", file=sys.stderr)
                return 1
            print(f"tables identical to {args.compare}/")
    except LbgError as exc:
        print(f"lbg-net experiment: {exc}", file=sys.stderr)
        return 2
    return 0
