"""`lbg-net export FILE.mcap --format ros2|json|csv|parquet [--out OUT]`: a recording in
formats other tools open (see docs/recording.md, Export)."""

from __future__ import annotations

#: lbg_net.record.export.FORMATS, spelled out so `lbg-net --help` imports no recording code
FORMATS = ("ros2", "json", "csv", "parquet")


def register(sub) -> None:
    p = sub.add_parser("export", help="convert a recording for Foxglove, ROS 2 tools, pandas",
                       description="Convert a recording: ros2 (MCAP, ROS 2 profile, CDR), json (MCAP, JSON "
                                   "messages with object JSON Schemas), csv or parquet (a folder, one table per key).")
    p.add_argument("file", help="recording (.mcap)")
    p.add_argument("--format", "-f", choices=FORMATS, default="ros2", help="output format")
    p.add_argument("--out", "-o", default=None,
                   help="output file (ros2, json) or folder (csv, parquet); default: beside FILE, "
                        "e.g. FILE.ros2.mcap or FILE_csv/")
    p.add_argument("--order", choices=("log", "publish"), default="log",
                   help="log: as the recorder received them; publish: by publish time (HLC), the order "
                        "they were sent in across hosts")
    p.add_argument("--cdr", choices=("direct", "typestore"), default="direct",
                   help="ros2: pack CDR directly, or through rosbags' typestore (the reference, slower)")
    p.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from lbg_net.commands.progress import bar
    from lbg_net.record.export import export, message_total
    from lbg_net.record.reader import RecordingReader

    RecordingReader(args.file)  # a missing or non-MCAP file: its error before any progress bar
    with bar(total=message_total(args.file), unit="msg", desc="export", quiet=args.quiet) as progress:
        report = export(args.file, args.out, args.format, order=args.order, cdr=args.cdr, overwrite=args.force,
                        progress=progress.to)
    print(report.describe())
    if report.damage is not None:
        print(f"lbg-net export: {args.file}: damaged; `lbg-net recover {args.file}` writes a readable copy",
              file=sys.stderr)
        return 1
    return 0
