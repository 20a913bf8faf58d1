"""`lbg-net info FILE`: channels, counts, duration and the session manifest of a recording."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("info", help="describe an MCAP recording")
    p.add_argument("file", help="recording (.mcap)")
    p.add_argument(
        "--manifest", action="store_true", help="also print the full setup YAML and recorder params"
    )
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from lbg_net.record.info import describe
    from lbg_net.record.reader import RecordingError, RecordingReader

    try:
        reader = RecordingReader(args.file).scan()
    except RecordingError as exc:
        print(f"lbg-net info: {exc}", file=sys.stderr)
        return 2
    print(describe(reader, full=args.manifest))
    if reader.damage is not None:
        print(
            f"lbg-net info: {args.file}: {reader.damage}; counts above stop there. "
            f"`lbg-net recover {args.file}` writes a readable copy.",
            file=sys.stderr,
        )
        return 1
    return 0
