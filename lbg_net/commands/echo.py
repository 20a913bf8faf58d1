"""`lbg-net echo KEY [--fields F ...] [--json] [--count N]`: print each message on a key
of a running setup, decoded and validated (invalid ones are counted on stderr)."""

from __future__ import annotations


def register(sub) -> None:
    from lbg_net.commands.introspect import add_bus_options

    p = sub.add_parser("echo", help="print the messages on a key (a running setup)")
    p.add_argument("key", help="key, relative to lbg/<rig>/ (wheel/state) or full; wildcards allowed (robot/*)")
    add_bus_options(p)
    p.add_argument("--fields", nargs="+", default=None, metavar="FIELD", help="print only these fields")
    p.add_argument("--json", action="store_true", help="one JSON object per line (key, fields)")
    p.add_argument("--count", type=int, default=0, metavar="N", help="stop after N messages (0: until Ctrl-C)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.set_defaults(func=main)


def format_message(key: str, msg, fields: list[str] | None, as_json: bool) -> str:
    """One line of ``lbg-net echo``: ``KEY name=value ...``, or a JSON object with the key."""
    import json

    from lbg_net.bus.wire import json_fields, message_text

    if as_json:
        return json.dumps({"key": key, **json_fields(msg, fields)}, separators=(",", ":"))
    return f"{key} {message_text(msg, fields)}"


def main(args) -> int:
    import sys
    import time

    import zenoh

    from lbg_net.bus.messages import decode
    from lbg_net.commands.introspect import join, resolve_key
    from lbg_net.errors import ConfigError, DecodeError

    session, rig, _ = join(args)
    try:
        key, cls = resolve_key(args.key, rig)
        if args.fields and cls is not None:
            names = list(cls.__dataclass_fields__)
            bad = [f for f in args.fields if f not in names]
            if bad:
                raise ConfigError(f"{cls.SCHEMA} has no field {bad[0]!r} (fields: {', '.join(names)})")
        channel = session.declare_subscriber(key, zenoh.handlers.FifoChannel(100_000))
        out = sys.stdout
        n = invalid = 0
        until = time.monotonic() + args.duration if args.duration else None
        try:
            while (not args.count or n < args.count) and (until is None or time.monotonic() < until):
                s = channel.try_recv()
                if s is None:
                    out.flush()
                    time.sleep(0.005)
                    continue
                try:
                    msg = decode(s.payload.to_bytes(), cls)
                except DecodeError as exc:
                    invalid += 1
                    print(f"lbg-net echo: {s.key_expr}: invalid ({exc})", file=sys.stderr)
                    continue
                fields = args.fields
                if fields and cls is None:  # a wildcard: keep the fields this type has
                    fields = [f for f in fields if f in msg.__dict__] or None
                out.write(format_message(str(s.key_expr), msg, fields, args.json) + "\n")
                n += 1
        except BrokenPipeError:  # `lbg-net echo ... | head`
            return 0
        finally:
            out.flush()
            channel.undeclare()
        if invalid:
            print(f"lbg-net echo: {invalid} invalid messages dropped", file=sys.stderr)
    finally:
        session.close()
    return 0
