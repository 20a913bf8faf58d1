"""`lbg-net launch CONFIG [--only SERVICE ...] [--duration S]`."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("launch", help="start the services of a setup file as processes")
    p.add_argument("config", help="setup YAML, or the name of a shipped one (sim_teleop.yaml)")
    p.add_argument("--only", nargs="+", metavar="SERVICE", help="start only these services")
    p.add_argument("--duration", type=float, default=None, help="stop everything after S seconds")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from lbg_net.errors import LbgError
    from lbg_net.ops.launch import Launcher

    from lbg_net.commands.setups import find_setup

    try:
        launcher = Launcher(find_setup(args.config), only=args.only, duration_s=args.duration)
    except LbgError as exc:
        print(f"lbg-net launch: {exc}", file=sys.stderr)
        return 2
    return launcher.run()
