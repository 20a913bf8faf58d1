"""`lbg-net record [CONFIG] -o FILE`: run a recorder in this process until Ctrl-C
(or ``--duration``). With CONFIG, its session, rig and ``recorder`` service params
are used (command-line options override them)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("record", help="record bus traffic to an MCAP file")
    p.add_argument(
        "config", nargs="?", default=None,
        help="setup YAML or a shipped setup's name (session, rig, recorder params)"
    )
    p.add_argument(
        "-o", "--output", default=None, help="MCAP file (default: the recorder params' path)"
    )
    p.add_argument(
        "--connect",
        nargs="+",
        default=None,
        metavar="ENDPOINT",
        help="Zenoh endpoint(s) to connect to",
    )
    p.add_argument(
        "--keys",
        nargs="+",
        default=None,
        metavar="KEYEXPR",
        help="key expressions (default lbg/**)",
    )
    p.add_argument("--rig", default=None, help="rig name for the file name and manifest")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.add_argument("--operator", default=None, help="operator's name or id, for the manifest")
    p.add_argument("--subject", default=None, help="subject id, for the manifest")
    p.add_argument("--notes", default=None, help="free text, for the manifest")
    p.add_argument("--label", default=None, help="class of this demonstration, for training")
    p.set_defaults(func=main)


def main(args) -> int:
    import dataclasses
    import sys
    from pathlib import Path

    from lbg_net.bus.config import service_params
    from lbg_net.errors import LbgError
    from lbg_net.logsetup import setup_logging
    from lbg_net.record.session import session_config
    from lbg_net.services.recorder import RecorderParams, RecorderService
    from lbg_net.bus.transport import Bus

    from lbg_net.commands.setups import find_setup

    setup_logging()
    try:
        if args.config:
            args.config = find_setup(args.config)
        cfg, rig = session_config(args.config, args.connect)
        params = RecorderParams()
        if args.config:
            params = service_params(args.config, "recorder", RecorderParams)
            params = dataclasses.replace(params, setup_file=params.setup_file or Path(args.config))
        overrides = {
            "path": Path(args.output) if args.output else None,
            "keys": tuple(args.keys or ()) or None,
            "operator": args.operator,
            "subject": args.subject,
            "notes": args.notes,
            "label": args.label,
        }
        params = dataclasses.replace(
            params, **{k: v for k, v in overrides.items() if v is not None}
        )
        bus = Bus.open(cfg, args.rig or rig or "rig1")
    except (LbgError, ValueError) as exc:
        print(f"lbg-net record: {exc}", file=sys.stderr)
        return 2
    service = RecorderService("recorder", bus.rig, params, bus)
    service.install_signal_handlers()
    try:
        service.run(args.duration)
    except LbgError as exc:
        print(f"lbg-net record: {exc}", file=sys.stderr)
        return 2
    return 1 if service.fault_detail else 0
