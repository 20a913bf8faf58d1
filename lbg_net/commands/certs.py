"""`lbg-net certs init DIR` (development CA + leaf certificates) and
`lbg-net certs check CERT KEY [--ca CA]`."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("certs", help="make or check TLS certificates for Zenoh (development PKI)")
    cmds = p.add_subparsers(dest="certs_command", metavar="ACTION", help="what to do with the certificates")
    init = cmds.add_parser("init", help="make a development CA and leaf certificates in DIR")
    init.add_argument("dir", help="output directory (created)")
    init.add_argument("--ip", action="append", default=None, metavar="ADDR",
                      help="IP SAN for every leaf (repeat; default 127.0.0.1 and 10.77.0.1-4)")
    init.add_argument("--dns", action="append", default=None, metavar="NAME",
                      help="DNS SAN for every leaf (repeat; default localhost; the common name is always added)")
    init.add_argument("--leaf", action="append", default=None, metavar="STEM=CN",
                      help="leaf file stem and common name (repeat; default router, operator.rig1, ...)")
    init.add_argument("--days", type=int, default=365)
    init.add_argument("--force", action="store_true", help="overwrite an existing CA in DIR")
    init.set_defaults(func=main_init)
    check = cmds.add_parser("check", help="check a certificate and key the way a session does")
    check.add_argument("cert")
    check.add_argument("key")
    check.add_argument("--ca", default=None, help="CA certificate the leaf must be signed by")
    check.set_defaults(func=main_check)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def main_init(args) -> int:
    import sys
    from pathlib import Path

    from lbg_net.security.certs import DEFAULT_DNS, DEFAULT_IPS, DEFAULT_LEAVES, init_dev_pki

    out = Path(args.dir)
    if (out / "ca.key").exists() and not args.force:
        print(f"lbg-net certs: {out / 'ca.key'} exists (use --force to replace the CA)", file=sys.stderr)
        return 2
    leaves = DEFAULT_LEAVES
    if args.leaf:
        leaves = {}
        for item in args.leaf:
            stem, sep, cn = item.partition("=")
            if not sep or not stem or not cn:
                print(f"lbg-net certs: --leaf {item!r}: expected STEM=COMMON_NAME", file=sys.stderr)
                return 2
            leaves[stem] = cn
    ids = init_dev_pki(out, leaves=leaves, dns=tuple(args.dns or DEFAULT_DNS),
                       ips=tuple(args.ip or DEFAULT_IPS), days=args.days)
    print(f"CA          {out / 'ca.crt'}")
    for ident in ids.values():
        print(f"{ident.name:<11} {ident.cert}  (CN={ident.common_name})")
    print("development certificates: keys are unencrypted; do not use them in production")
    return 0


def main_check(args) -> int:
    import sys
    from pathlib import Path

    from lbg_net.errors import ConfigError
    from lbg_net.security.certs import check_leaf, common_name

    try:
        check_leaf(Path(args.cert), Path(args.key), Path(args.ca) if args.ca else None)
    except ConfigError as exc:
        print(f"lbg-net certs: {exc}", file=sys.stderr)
        return 1
    print(f"ok: {args.cert} (CN={common_name(Path(args.cert))})")
    return 0
