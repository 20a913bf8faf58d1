"""`lbg-net hz KEY [--window S]`: the rate of a key on a running setup, once a second:
rate over the window, mean/min/max/std of the intervals (like ``ros2 topic hz``).
Intervals are between the samples' HLC timestamps (when they were published), so they
do not depend on when this tool happened to take them off the bus."""

from __future__ import annotations


def register(sub) -> None:
    from lbg_net.commands.introspect import add_bus_options

    p = sub.add_parser("hz", help="the rate of a key (a running setup)")
    p.add_argument("key", help="key, relative to lbg/<rig>/ (phantom/state) or full")
    add_bus_options(p)
    p.add_argument("--window", type=float, default=5.0, metavar="S", help="statistics over the last S seconds")
    p.add_argument("--period", type=float, default=1.0, metavar="S", help="print every S seconds")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.set_defaults(func=main)


def interval_stats(arrivals: list[float]) -> tuple[float, float, float, float, float] | None:
    """(rate Hz, mean, min, max, std of the intervals in s) of arrival times, or None."""
    if len(arrivals) < 2:
        return None
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    mean = sum(gaps) / len(gaps)
    std = (sum((g - mean) ** 2 for g in gaps) / len(gaps)) ** 0.5
    return (len(gaps) / (arrivals[-1] - arrivals[0]) if arrivals[-1] > arrivals[0] else 0.0, mean, min(gaps),
            max(gaps), std)


def main(args) -> int:
    import time
    from collections import deque

    import zenoh

    from lbg_net.commands.introspect import join, resolve_key

    session, rig, _ = join(args)
    try:
        key, _ = resolve_key(args.key, rig)
        channel = session.declare_subscriber(key, zenoh.handlers.FifoChannel(100_000))
        arrivals: deque[float] = deque()
        start = time.monotonic()
        next_print = start + args.period
        until = start + args.duration if args.duration else None
        try:
            while until is None or time.monotonic() < until:
                while (s := channel.try_recv()) is not None:
                    ts = s.timestamp
                    arrivals.append(ts.get_time_as_ntp64().as_nanos() * 1e-9 if ts is not None else time.time())
                while arrivals and arrivals[0] < arrivals[-1] - args.window:
                    arrivals.popleft()
                now = time.monotonic()
                if now >= next_print:
                    next_print += args.period
                    stats = interval_stats(list(arrivals))
                    if stats is None:
                        print(f"{key}: no messages in the last {args.window:g} s", flush=True)
                    else:
                        rate, mean, lo, hi, std = stats
                        print(f"{key}: {rate:.1f} Hz  mean {mean * 1e3:.3f} ms  min {lo * 1e3:.3f} ms  "
                              f"max {hi * 1e3:.3f} ms  std {std * 1e3:.3f} ms  window {len(arrivals)}", flush=True)
                time.sleep(0.02)
        except BrokenPipeError:
            return 0
        finally:
            channel.undeclare()
    finally:
        session.close()
    return 0
