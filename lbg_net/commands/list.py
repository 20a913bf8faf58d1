"""`lbg-net list`: the services alive on a running setup (liveliness), their state and
loop rate (from health), and the topics seen with their rates."""

from __future__ import annotations


def register(sub) -> None:
    from lbg_net.commands.introspect import add_bus_options

    p = sub.add_parser("list", help="services alive, their state and rate, topics seen (a running setup)")
    add_bus_options(p)
    p.add_argument("--window", type=float, default=1.5, metavar="S",
                   help="how long to listen for health and topic rates (health comes twice a second)")
    p.set_defaults(func=main)


def main(args) -> int:
    import time

    import zenoh

    from lbg_net.bus.messages import Health, decoder_for
    from lbg_net.errors import DecodeError
    from lbg_net.commands.introspect import drain, join

    session, rig, source = join(args)
    try:
        alive = sorted(str(r.ok.key_expr).rsplit("/", 1)[1]
                       for r in session.liveliness().get(f"lbg/{rig}/@alive/*", timeout=1.0) if r.ok is not None)
        channel = session.declare_subscriber(f"lbg/{rig}/**", zenoh.handlers.FifoChannel(200_000))
        samples: list = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < args.window:
            drain(channel, samples)
            time.sleep(0.02)
        drain(channel, samples)
        span = time.monotonic() - t0
        channel.undeclare()
    finally:
        session.close()
    counts: dict[str, int] = {}
    health: dict[str, Health] = {}
    decode_health = decoder_for(Health)
    for _, s in samples:
        key = str(s.key_expr)
        counts[key] = counts.get(key, 0) + 1
        if key.endswith("/health"):
            try:
                h = decode_health(s.payload.to_bytes())
            except DecodeError:
                continue
            health[h.service] = h
    print(f"rig {rig} ({source}): {len(alive)} services alive")
    print(f"{'service':<18}{'state':<10}{'loop Hz':>9}{'late %':>8}  detail")
    for name in sorted(set(alive) | set(health)):
        h = health.get(name)
        mark = "" if name in alive else "  (no liveliness token)"
        if h is None:
            print(f"{name:<18}{'?':<10}{'':>9}{'':>8}  no health within {args.window:g} s{mark}")
            continue
        late = 100.0 * h.late_cycles / h.cycles if h.cycles else 0.0
        print(f"{name:<18}{h.state:<10}{h.rate_hz:>9.0f}{late:>8.2f}  {h.detail}{mark}")
    print(f"\n{'topic':<44}{'Hz':>9}{'samples':>9}  encoding")
    encodings = {str(s.key_expr): str(s.encoding) for _, s in samples}
    for key in sorted(counts):
        print(f"{key:<44}{counts[key] / span:>9.1f}{counts[key]:>9}  {encodings[key]}")
    return 0
