"""`lbg-net router CONFIG`: a Zenoh router in this process (no separate binary).

CONFIG is a YAML file whose ``session`` mapping is a :class:`lbg_net.bus.config.SessionConfig`
(TLS, auth, access control, listen endpoints); ``mode`` is forced to ``router``.
Blocks until SIGINT/SIGTERM.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("router", help="run a Zenoh router (TLS / auth / access control from a YAML file)")
    p.add_argument("config", help="router YAML (a `session:` mapping)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys

    from lbg_net.errors import LbgError
    from lbg_net.logsetup import setup_logging
    from lbg_net.security.router import run_router

    setup_logging()
    try:
        return run_router(args.config, duration_s=args.duration)
    except LbgError as exc:
        print(f"lbg-net router: {exc}", file=sys.stderr)
        return 2
