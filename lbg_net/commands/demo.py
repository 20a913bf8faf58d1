"""`lbg-net demo`: the whole simulated teleoperation setup in loopback, one track,
then a results table."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the simulated loopback demo and print results")
    p.add_argument("--config", default=None, help="setup YAML (default: the shipped sim_teleop.yaml)")
    p.add_argument("--timeout", type=float, default=90.0, help="give up after S seconds")
    p.add_argument("--verbose", action="store_true", help="show the services' logs")
    p.set_defaults(func=main)


def main(args) -> int:
    from lbg_net.demo import run_drive_demo

    return run_drive_demo(args.config, timeout_s=args.timeout, verbose=args.verbose)
