"""`lbg-net run CONFIG SERVICE`: run one service of a setup in this process."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("run", help="run one service of a setup file in this process")
    p.add_argument("config", help="setup YAML, or the name of a shipped one")
    p.add_argument("service", help="service name in the setup")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from lbg_net.bus.config import read_setup
    from lbg_net.errors import LbgError
    from lbg_net.logsetup import setup_logging
    from lbg_net.services import run_service

    from lbg_net.commands.setups import find_setup

    setup_logging()
    try:
        args.config = find_setup(args.config)
        setup = read_setup(args.config)
        if args.service not in setup.services:
            print(f"lbg-net run: {args.config}: no service {args.service!r}", file=sys.stderr)
            return 2
        return run_service(args.service, setup.services[args.service], setup.rig, setup.session,
                           duration_s=args.duration, file=str(args.config))
    except LbgError as exc:
        print(f"lbg-net run: {exc}", file=sys.stderr)
        return 2
