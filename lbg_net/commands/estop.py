"""`lbg-net estop`: stop every output of a running rig and hold it stopped (latched);
`lbg-net estop --release --identity experimenter --pki DIR` lifts the latch with a
release signed by that identity's key (docs/hardware.md, "E-stop").

Engaging needs nothing: anyone on the rig may stop it. ``--hold`` keeps engaging every
0.5 s until stopped (a held button: a release while it runs is latched again by the
next repeat); ending this command, even with SIGKILL, never releases anything. The
command then prints each output service's latch (its ``<segment>/estop`` state) and
exits 0 if every service that answered is in the state asked for, 1 if one is not
(e.g. a refused release: the reason is printed) or none answered.

On a secured rig (``--connect tls/...``) the session uses ``--pki``'s CA and the
identity's certificate and key (mutual TLS; or ``--user`` on a user/password router,
the options every tool has, :func:`lbg_net.commands.introspect.add_identity_options`):
the router's ACL lets only the experimenter put a release.
"""

from __future__ import annotations

REPEAT_S = 0.5


def register(sub) -> None:
    from lbg_net.commands.introspect import add_bus_options, add_identity_options

    p = sub.add_parser("estop", help="e-stop a running rig (latched), or --release it with a signed release")
    add_bus_options(p)
    add_identity_options(p, identity_default="experimenter",
                         identity_help="the leaf that signs a release and, on a tls/ router, joins with mutual TLS")
    p.add_argument("--release", action="store_true", help="release the latch (needs --pki and --identity)")
    p.add_argument("--reason", default="", help="why (goes into every service's log)")
    p.add_argument("--hold", action="store_true", help="keep engaging every 0.5 s until Ctrl-C / SIGTERM")
    p.add_argument("--wait", type=float, default=1.0, metavar="S",
                   help="how long to collect the services' latch states")
    p.set_defaults(func=main)


def _release_message(args, rig: str):
    from lbg_net.bus.estop_auth import make_release
    from lbg_net.commands.introspect import identity_files
    from lbg_net.errors import ConfigError

    if args.pki is None:
        raise ConfigError("--release needs --pki DIR (the rig PKI with the identity's certificate and key)")
    return make_release(rig, *identity_files(args.pki, args.identity), seq=1)


def _issuer() -> str:
    import getpass
    import socket

    return f"{getpass.getuser()}@{socket.gethostname()}"


def state_table(states: dict) -> str:
    rows = [f"{'service':<16}{'latched':<9}{'refused':>8}  detail"]
    for name in sorted(states):
        s = states[name]
        detail = s.engaged_by if s.latched else ""
        if s.last_refusal:
            detail = f"{detail}; last refusal {s.last_refusal}".lstrip("; ")
        rows.append(f"{name:<16}{'yes' if s.latched else 'no':<9}{s.releases_refused:>8}  {detail}")
    return "\n".join(rows)


def main(args) -> int:
    import signal
    import threading
    import time

    from lbg_net.bus.messages import ESTOP_ENGAGE, ESTOP_RELEASE, EstopEngage, EstopState, decoder_for, encode
    from lbg_net.errors import DecodeError

    from lbg_net.commands.introspect import join

    session, rig, _ = join(args)   # on a tls/ router: mutual TLS with the identity's leaf
    states: dict[str, EstopState] = {}
    decode = decoder_for(EstopState)

    def on_state(sample) -> None:
        try:
            s = decode(sample.payload.to_bytes())
        except DecodeError:
            return
        states[s.service] = s

    stop = threading.Event()
    try:
        session.declare_subscriber(f"lbg/{rig}/*/estop", on_state)
        if args.release:
            msg = _release_message(args, rig)
            session.put(ESTOP_RELEASE.key(rig), encode(msg))
            stop.wait(args.wait)
        else:
            key, issuer = ESTOP_ENGAGE.key(rig), _issuer()

            def engage(seq: int) -> None:
                session.put(key, encode(EstopEngage(seq=seq, stamp_s=time.monotonic(), issuer=issuer,
                                                    reason=args.reason)))

            engage(1)
            if args.hold:
                signal.signal(signal.SIGTERM, lambda *_: stop.set())
                print(f"e-stop engaged on rig {rig}, held (Ctrl-C ends holding; it does not release)", flush=True)
                seq = 1
                while not stop.wait(REPEAT_S):
                    seq += 1
                    engage(seq)
            else:
                stop.wait(args.wait)
        for reply in session.get(f"lbg/{rig}/*/estop", timeout=0.5):   # anyone that did not publish yet
            if reply.ok is not None:
                on_state(reply.ok)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()
    want = not args.release
    print(f"rig {rig}: " + ("release sent" if args.release else "e-stop engaged") + "\n" + state_table(states))
    return 0 if states and all(s.latched == want for s in states.values()) else 1
