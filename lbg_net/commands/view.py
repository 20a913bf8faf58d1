"""`lbg-net view [CONFIG | FILE.mcap] [--connect URL | --save FILE.rrd]`: live
telemetry of a running setup, or a recorded session, in Rerun."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("view", help="show live or recorded telemetry in Rerun")
    p.add_argument("target", nargs="?", default=None,
                   help="setup YAML or a shipped setup's name (live), or a recording .mcap")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--connect",
        default=None,
        metavar="URL",
        help="send to a running viewer, e.g. rerun+http://host:9876/proxy",
    )
    where.add_argument(
        "--save", default=None, metavar="FILE.rrd", help="write an .rrd file instead of showing"
    )
    p.add_argument(
        "--bus",
        nargs="+",
        default=None,
        metavar="ENDPOINT",
        help="Zenoh endpoint(s) to join (live)",
    )
    p.add_argument("--rig", default=None, help="rig to show (live; default: the setup's)")
    p.add_argument("--world", default=None, help="obstacle world YAML to draw on the map")
    p.add_argument(
        "--max-rate", type=float, default=None, metavar="HZ", help="display rate per stream"
    )
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds (live)")
    p.set_defaults(func=main)


def main(args) -> int:
    import dataclasses
    import sys
    from pathlib import Path

    from lbg_net.bus.config import load_yaml, service_params
    from lbg_net.errors import LbgError

    try:
        import rerun  # noqa: F401 - the viz extra
    except ImportError:
        print("lbg-net view needs Rerun (the viz extra): pip install 'lbg-net[viz]'", file=sys.stderr)
        return 2
    from lbg_net.viz.telemetry import DisplayParams, Sink

    # the command shows by default (spawn), whatever sink a setup's viewer service uses
    sink = (
        Sink("save", path=args.save)
        if args.save
        else Sink("connect", url=args.connect)
        if args.connect
        else Sink("spawn")
    )
    try:
        if args.target and Path(args.target).suffix == ".mcap":
            from lbg_net.viz.recording import view_recording

            display = DisplayParams(max_rate_hz=args.max_rate) if args.max_rate else DisplayParams()
            world = load_yaml(args.world) if args.world else None
            rep = view_recording(args.target, sink, display, world)
            print(
                f"lbg-net view: {rep.messages} messages, {rep.logged} shown, {rep.decimated} decimated"
                + (f"; skipped {', '.join(rep.skipped_channels)}" if rep.skipped_channels else "")
            )
            if rep.damage:
                print(
                    f"lbg-net view: {args.target}: {rep.damage}; shown up to there", file=sys.stderr
                )
                return 1
            return 0
        from lbg_net.commands.setups import find_setup
        from lbg_net.logsetup import setup_logging
        from lbg_net.record.session import session_config

        if args.target:
            args.target = find_setup(args.target)
        from lbg_net.services.viewer import ViewerParams, ViewerService
        from lbg_net.bus.transport import Bus

        setup_logging()
        cfg, rig = session_config(args.target, args.bus)
        params = ViewerParams()
        if args.target:
            params = service_params(args.target, "viewer", ViewerParams)
            if params.world is None:  # draw the world the setup's robot drives in
                from lbg_net.record.manifest import find_in_setup

                _, world = find_in_setup(load_yaml(args.target), Path(args.target).resolve().parent)
                params = dataclasses.replace(params, world=world)
        changes = {
            "sink": sink.kind,
            "url": sink.url,
            "save": Path(sink.path) if sink.path else None,
        }
        if args.world:
            changes["world"] = Path(args.world)
        if args.max_rate:
            changes["display"] = dataclasses.replace(params.display, max_rate_hz=args.max_rate)
        params = dataclasses.replace(params, **changes)
        bus = Bus.open(cfg, args.rig or rig or "rig1")
    except (LbgError, ValueError) as exc:
        print(f"lbg-net view: {exc}", file=sys.stderr)
        return 2
    service = ViewerService("viewer", bus.rig, params, bus)
    service.install_signal_handlers()
    service.run(args.duration)
    return 0
