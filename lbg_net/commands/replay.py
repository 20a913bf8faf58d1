"""`lbg-net replay FILE [--rate R] [--loop] [--keys ...] [--remap OLD=NEW] [--config SETUP.yaml | --connect EP]`."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("replay", help="republish a recording on the bus with its original timing")
    p.add_argument("file", help="recording (.mcap)")
    p.add_argument(
        "--rate",
        type=float,
        default=1.0,
        help="speed factor (1 = real time, 0 = as fast as possible)",
    )
    p.add_argument("--loop", action="store_true", help="start over at the end until interrupted")
    p.add_argument(
        "--keys", nargs="+", default=(), metavar="KEYEXPR", help="replay only these key expressions"
    )
    p.add_argument(
        "--reliable",
        action="store_true",
        default=None,
        help="never drop under congestion (default only with --rate 0)",
    )
    p.add_argument(
        "--remap",
        nargs="+",
        default=(),
        metavar="OLD=NEW",
        help="rewrite key prefixes, e.g. lbg/rig1=lbg/replay",
    )
    bus = p.add_mutually_exclusive_group()
    bus.add_argument("--config", default=None, help="setup YAML whose session to join")
    bus.add_argument(
        "--connect",
        nargs="+",
        default=None,
        metavar="ENDPOINT",
        help="Zenoh endpoint(s) to connect to",
    )
    p.set_defaults(func=main)


def main(args) -> int:
    import signal
    import sys
    import threading

    from lbg_net.errors import LbgError
    from lbg_net.record.reader import RecordingReader
    from lbg_net.record.replay import Replayer, ReplayOptions, parse_remap
    from lbg_net.record.session import session_config, wait_connected
    from lbg_net.bus.transport import open_session

    def note(text: str) -> None:
        print(f"lbg-net replay: {text}", file=sys.stderr)

    try:
        options = ReplayOptions(
            rate=args.rate,
            loop=args.loop,
            keys=tuple(args.keys),
            remap=parse_remap(args.remap),
            reliable=args.reliable,
        )
        cfg, _ = session_config(args.config, args.connect)
        reader = RecordingReader(args.file)  # fails early on a missing or non-MCAP file
    except (LbgError, ValueError) as exc:
        note(str(exc))
        return 2
    if not reader.finalised:
        note(f"{args.file} was not finalised (recorder killed?); replaying what is readable")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(cfg)
    if not wait_connected(session):
        note("no peer or router reachable yet; publishing anyway")
    replayer = Replayer(args.file, session, options, on_note=note)
    try:
        report = replayer.run(stop)
    except KeyboardInterrupt:
        return 130
    finally:
        replayer.close()
        session.close()
    p50, p99, worst = report.lateness_percentiles()
    print(
        f"replayed {report.messages} messages on {len(report.per_key)} keys in {report.passes} pass(es); "
        f"timing error p50 {p50 * 1e3:.3f} ms, p99 {p99 * 1e3:.3f} ms, max {worst * 1e3:.3f} ms; "
        f"{len(report.skipped)} channel(s) skipped"
    )
    return 1 if report.damage else 0
