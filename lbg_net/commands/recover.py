"""`lbg-net recover FILE [-o OUT]`: rewrite a damaged or unfinalised recording readably."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "recover", help="copy the readable part of a damaged MCAP recording into a new file"
    )
    p.add_argument("file", help="damaged recording")
    p.add_argument("-o", "--output", default=None, help="output file (default FILE.recovered.mcap)")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from lbg_net.record.recover import RecordingError, recover

    try:
        report = recover(args.file, args.output)
    except RecordingError as exc:
        print(f"lbg-net recover: {exc}; nothing to save", file=sys.stderr)
        return 2
    except OSError as exc:
        print(
            f"lbg-net recover: cannot write {args.output or 'the output'}: {exc.strerror}",
            file=sys.stderr,
        )
        return 2
    print(report.describe())
    return 0
