"""`lbg-net status`: the health table of a running setup, refreshed live (Ctrl-C stops;
``--once`` prints one table)."""

from __future__ import annotations


def register(sub) -> None:
    from lbg_net.commands.introspect import add_bus_options

    p = sub.add_parser("status", help="live health table of a running setup")
    add_bus_options(p)
    p.add_argument("--once", action="store_true", help="print one table (after a round of health) and exit")
    p.add_argument("--period", type=float, default=1.0, metavar="S", help="refresh every S seconds")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.set_defaults(func=main)


def health_table(health: dict, alive: set[str], now: float) -> str:
    """One row per service: state, loop rate, cycles, late %, p99/max lateness, rejects, age, detail."""
    rows = [f"{'service':<16}{'alive':<7}{'state':<10}{'Hz':>7}{'cycles':>10}{'late %':>8}{'p99 ms':>8}"
            f"{'max ms':>8}{'rejected':>9}{'age s':>7}  detail"]
    for name in sorted(set(health) | alive):
        entry = health.get(name)
        live = "yes" if name in alive else "no"
        if entry is None:
            rows.append(f"{name:<16}{live:<7}{'?':<10}")
            continue
        h, seen = entry
        late = 100.0 * h.late_cycles / h.cycles if h.cycles else 0.0
        rows.append(f"{name:<16}{live:<7}{h.state:<10}{h.rate_hz:>7.0f}{h.cycles:>10}{late:>8.2f}"
                    f"{h.p99_late_s * 1e3:>8.3f}{h.max_late_s * 1e3:>8.3f}{sum(h.rejected.values()):>9}"
                    f"{now - seen:>7.1f}  {h.detail}")
    return "\n".join(rows)


def main(args) -> int:
    import sys
    import time

    import zenoh

    from lbg_net.bus.messages import Health, decoder_for
    from lbg_net.commands.introspect import join
    from lbg_net.errors import DecodeError

    session, rig, source = join(args)
    health: dict[str, tuple[Health, float]] = {}
    alive: set[str] = set()
    decode = decoder_for(Health)

    def on_health(sample) -> None:  # twice a second per service: a callback is cheap here
        try:
            h = decode(sample.payload.to_bytes())
        except DecodeError:
            return
        health[h.service] = (h, time.monotonic())

    def on_alive(sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[1]
        (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(name)

    tty = sys.stdout.isatty()
    try:
        session.declare_subscriber(f"lbg/{rig}/*/health", on_health)
        session.liveliness().declare_subscriber(f"lbg/{rig}/@alive/*", on_alive, history=True)
        start = time.monotonic()
        if args.once:
            time.sleep(max(args.period, 0.7))  # one round of health (every 0.5 s)
            print(f"rig {rig} ({source})\n" + health_table(health, alive, time.monotonic()))
            return 0
        while args.duration is None or time.monotonic() - start < args.duration:
            time.sleep(args.period)
            table = f"rig {rig} ({source})  {time.strftime('%H:%M:%S')}\n" + health_table(health, alive,
                                                                                          time.monotonic())
            print(("\x1b[H\x1b[2J" if tty else "") + table + ("" if tty else "\n"), flush=True)
    except BrokenPipeError:
        return 0
    finally:
        session.close()
    return 0
