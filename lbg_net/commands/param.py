"""`lbg-net param get SERVICE [PATH]` and `lbg-net param set SERVICE PATH VALUE`: the live
parameters of a running setup's services (docs/parameters.md). PATH is dotted
(``wheel.steer_torque_limit_nm``); VALUE is YAML or JSON (``sg_vic``, ``0.5``,
``"{stiffness: 5.0}"``). A refused set prints the service's reason (exit 2) and changes nothing.
On a secured rig: ``--connect tls/HOST:PORT --pki DIR --identity experimenter.rig1`` (mutual
TLS) or ``--pki DIR --user experimenter-rig1 --password-file FILE`` (user/password)."""

from __future__ import annotations


def register(sub) -> None:
    from lbg_net.commands.introspect import add_bus_options, add_identity_options

    p = sub.add_parser("param", help="get or set the live parameters of a running service")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, help="get or set")
    get = verbs.add_parser("get", help="print a service's params (or the sub-tree at PATH) as JSON")
    get.add_argument("service", help="the service's name in the setup (e.g. guidance)")
    get.add_argument("path", nargs="?", default="", help="dotted key within its params (default: all)")
    put = verbs.add_parser("set", help="set the sub-tree at PATH of a service's params to VALUE")
    put.add_argument("service", help="the service's name in the setup (e.g. guidance)")
    put.add_argument("path", help="dotted key within its params (e.g. mode, wheel.steer_torque_limit_nm)")
    put.add_argument("value", help="the new value, YAML or JSON")
    for v in (get, put):
        add_bus_options(v)
        add_identity_options(v, identity_help="who this tool is on a tls/ router with mutual TLS (the ACL lets "
                                              "only the experimenter query parameters)")
        v.add_argument("--timeout", type=float, default=5.0, metavar="S", help="wait S seconds for the answer")
        v.set_defaults(func=main)


def parse_value(text: str):
    """VALUE as the setup YAML would read it; ConfigError naming it if it is not YAML."""
    import yaml

    from lbg_net.errors import ConfigError

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"VALUE {text!r} is not YAML/JSON: {getattr(exc, 'problem', None) or exc}") from None


def main(args) -> int:
    import getpass
    import json
    import socket

    from lbg_net.bus.params import ParamClient
    from lbg_net.commands.introspect import join

    value = parse_value(args.value) if args.verb == "set" else None
    session, rig, _ = join(args)
    try:
        client = ParamClient(session, rig, timeout_s=args.timeout,
                             source=f"lbg-net param ({getpass.getuser()}@{socket.gethostname()})")
        if args.verb == "get":
            print(json.dumps(client.get(args.service, args.path), indent=2))
        else:
            applied = client.set(args.service, args.path, value)
            print(f"{args.service}: {args.path} = {json.dumps(applied)} (applied)")
    finally:
        session.close()
    return 0
