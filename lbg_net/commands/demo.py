"""`lbg-net demo`: the whole simulated teleoperation setup in loopback, one track,
then a results table."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the simulated loopback demo and print results")
    p.add_argument("--config", default=None,
                   help="run just this setup YAML once (e.g. configs/sim_teleop.yaml) instead of the full story")
    p.add_argument("--out", default=None, help="working folder for models and generated setups (default: a temp dir)")
    p.add_argument("--quick", action="store_true", help="fewer demonstrations and EM iterations")
    p.add_argument("--robot", choices=("sim", "ros2"), default="sim",
                   help="the simulated DaNI, or a stand-in ROS 2 robot over rmw_zenoh (docs/ros2.md)")
    p.add_argument("--seed", type=int, default=28, help="seed of the simulated novice")
    p.add_argument("--timeout", type=float, default=90.0, help="give up after S seconds")
    p.add_argument("--verbose", action="store_true", help="show the services' logs")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def main(args) -> int:
    from lbg_net.commands.progress import bar
    from lbg_net.commands.setups import find_setup
    from lbg_net.ops.demo import run_drive_demo, run_full_demo

    if args.config:
        return run_drive_demo(find_setup(args.config), timeout_s=args.timeout, verbose=args.verbose)
    with bar(total=4, desc="demo", unit="stage", quiet=args.quiet) as progress:
        return run_full_demo(args.out, timeout_s=args.timeout, verbose=args.verbose, quick=args.quick,
                             seed=args.seed, robot=args.robot, progress=progress.report)
