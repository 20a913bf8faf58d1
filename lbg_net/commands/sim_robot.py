"""`lbg-net sim-robot --world W [--port P] [--bind ADDR]`: the robot side of the DaNI
UDP protocol, simulated, as its own process (stands in for the sbRIO program)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("sim-robot", help="simulate the DaNI robot behind the UDP protocol")
    p.add_argument("--world", required=True, help="world YAML (e.g. configs/worlds/slalom.yaml)")
    p.add_argument("--port", type=int, default=None, help="UDP port to listen on (0: any free port; "
                   "default: the protocol's 9750)")
    p.add_argument("--bind", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--rate", type=float, default=100.0, help="physics and feedback rate, Hz (default 100)")
    p.add_argument("--no-pose", action="store_true", help="send no pose, like a robot without localisation")
    p.add_argument("--seed", type=int, default=0, help="ultrasonic noise seed")
    p.set_defaults(func=main)


def main(args) -> int:
    import signal
    import sys
    import threading
    from pathlib import Path

    from lbg_net.devices.robot import protocol
    from lbg_net.devices.robot.robot_sim import RobotSimParams, RobotSimulator
    from lbg_net.errors import LbgError
    from lbg_net.logsetup import setup_logging

    setup_logging()
    try:
        params = RobotSimParams(
            world=Path(args.world), port=protocol.DEFAULT_PORT if args.port is None else args.port,
            bind=args.bind, rate_hz=args.rate, report_pose=not args.no_pose, seed=args.seed,
        )
        sim = RobotSimulator(params)
        sim.open()
    except (LbgError, ValueError) as exc:
        print(f"lbg-net sim-robot: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    host, port = sim.address
    print(f"sim-robot listening on udp {host}:{port} (protocol v{protocol.VERSION}, "
          f"session {sim.session:#010x})", flush=True)
    try:
        sim.run(stop)
    finally:
        sim.close()
    print(f"sim-robot stopped (rejected: {sim.rejects or 'none'})", flush=True)
    return 0
