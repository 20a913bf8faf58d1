"""Zenoh access-control policy for lbg rigs, generated from who-is-who.

The router enforces it (services are Zenoh *clients* of the router in a secured
setup, so every message crosses it). Default: deny. Per rig:

* every member (operator station, compute host, robot host, monitors) may declare
  subscribers on, and receive, the rig's keys, and see liveliness tokens;
* each role may publish (``put``) only under its own bus segments and declare
  liveliness tokens only for itself: the operator station ``wheel``, ``phantom`` and
  ``teleop`` (drive commands), the compute host ``guidance`` (impedance commands) and
  ``inference``, the robot host ``robot`` (robot state, ultrasonic);
* only the experimenter queries the services' live parameters
  (``lbg/<rig>/@param/**``, :mod:`lbg_net.bus.params`: get and set); each service host may
  answer (declare queryables and reply) only for its own services' parameters. The
  experimenter publishes nothing else but the study trial markers
  (``lbg/<rig>/study/trial``, `lbg-net study run`) and otherwise reads like every member;
* e-stop (:mod:`lbg_net.bus.estop`): every member may put an engage
  (``lbg/<rig>/estop/engage``) and query or answer the services' latch states
  (``lbg/<rig>/*/estop``); only the experimenter may put a release
  (``lbg/<rig>/estop/release``) — on top of the signature each service checks;
* nobody else (an identity no subject names) may do anything.

Subjects match TLS certificate common names (mutual TLS) and/or user names
(user/password authentication). Liveliness keys ``lbg/<rig>/@alive/<service>``
contain a verbatim chunk (``@alive``), which ``lbg/<rig>/**`` does not match, so
they are listed explicitly; so are the parameter keys (``@param``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lbg_net.bus import catalog
from lbg_net.bus.messages import ESTOP_ENGAGE, ESTOP_RELEASE, STUDY_TRIAL

#: what each role may publish, as bus segments (``lbg/<rig>/<segment>/**``), from the catalog
ROLE_SEGMENTS: dict[str, tuple[str, ...]] = {host: catalog.publish_segments(host) for host in catalog.HOSTS}
#: the person running a study: runs no service, may get and set live parameters
EXPERIMENTER = "experimenter"
ROLES: tuple[str, ...] = (*ROLE_SEGMENTS, EXPERIMENTER)

_PUBLISH = ["put", "delete"]
_SUBSCRIBE = ["declare_subscriber"]
_LIVELINESS_WATCH = ["declare_liveliness_subscriber", "liveliness_query"]


@dataclass(frozen=True)
class Member:
    """One identity of a rig: its ``role`` (a key of :data:`ROLE_SEGMENTS`), the
    certificate common names and user names it is known by, and the service names
    it runs (for its liveliness tokens)."""

    role: str
    cert_common_names: tuple[str, ...] = ()
    usernames: tuple[str, ...] = ()
    services: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"unknown role {self.role!r} (known: {', '.join(ROLES)})")
        if not (self.cert_common_names or self.usernames):
            raise ValueError(f"member with role {self.role!r} names no certificate or user")


@dataclass(frozen=True)
class RigPolicy:
    rig: str
    members: tuple[Member, ...]


@dataclass(frozen=True)
class AclSpec:
    rigs: tuple[RigPolicy, ...]
    #: identities allowed everything (the router itself when routers are chained)
    admins: tuple[Member, ...] = field(default_factory=tuple)


def _rule(rule_id: str, messages: list[str], key_exprs: list[str], flows: list[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "messages": list(messages), "flows": list(flows),
            "key_exprs": key_exprs}


def _subjects(subject_id: str, m: Member) -> list[dict]:
    """One subject per kind of identity: Zenoh matches a subject only when *all* its
    attribute kinds match, and a member is known by a certificate *or* a user name."""
    out = []
    if m.cert_common_names:
        out.append({"id": f"{subject_id}:cert", "cert_common_names": list(m.cert_common_names)})
    if m.usernames:
        out.append({"id": f"{subject_id}:user", "usernames": list(m.usernames)})
    return out


def build_acl(spec: AclSpec) -> dict:
    """The ``access_control`` section (plain data, JSON/YAML-ready)."""
    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []
    for rp in spec.rigs:
        rig = rp.rig
        read_id = f"{rig}:read"
        rules.append(_rule(read_id, _SUBSCRIBE + ["put", "delete", "reply"] + _LIVELINESS_WATCH + ["liveliness_token"],
                           [f"lbg/{rig}/**", f"lbg/{rig}/@alive/**"], ["egress"]))
        rules.append(_rule(f"{rig}:subscribe", _SUBSCRIBE + _LIVELINESS_WATCH,
                           [f"lbg/{rig}/**", f"lbg/{rig}/@alive/**"], ["ingress"]))
        estop = [f"{rig}:estop-engage", f"{rig}:estop-state"]
        rules.append(_rule(estop[0], ["put"], [ESTOP_ENGAGE.key(rig)], ["ingress"]))
        rules.append(_rule(estop[1], ["query", "declare_queryable", "reply"], [f"lbg/{rig}/*/estop"],
                           ["ingress", "egress"]))
        for i, m in enumerate(rp.members):
            sid = f"{rig}:{m.role}:{i}"
            subs = _subjects(sid, m)
            subjects.extend(subs)
            own: list[str] = []
            keys = [f"lbg/{rig}/{seg}/**" for seg in ROLE_SEGMENTS.get(m.role, ())]
            if keys:
                rid = f"{sid}:publish"
                rules.append(_rule(rid, _PUBLISH, keys, ["ingress"]))
                own.append(rid)
            if m.services:
                rid = f"{sid}:alive"
                rules.append(_rule(rid, ["liveliness_token"],
                                   [f"lbg/{rig}/@alive/{s}" for s in m.services], ["ingress"]))
                own.append(rid)
                params = [f"lbg/{rig}/@param/{s}/**" for s in m.services]
                rules.append(_rule(f"{sid}:params-answer", ["declare_queryable", "reply"], params, ["ingress"]))
                rules.append(_rule(f"{sid}:params-hear", ["query"], params, ["egress"]))
                own += [f"{sid}:params-answer", f"{sid}:params-hear"]
            if m.role == EXPERIMENTER:
                params = [f"lbg/{rig}/@param/**"]
                rules.append(_rule(f"{sid}:params-ask", ["query"], params, ["ingress"]))
                rules.append(_rule(f"{sid}:params-answers", ["reply", "declare_queryable"], params, ["egress"]))
                rules.append(_rule(f"{sid}:estop-release", ["put"], [ESTOP_RELEASE.key(rig)], ["ingress"]))
                # the study runner's trial markers (lbg-net study run, docs/studies.md)
                rules.append(_rule(f"{sid}:study", ["put"], [STUDY_TRIAL.key(rig)], ["ingress"]))
                own += [f"{sid}:params-ask", f"{sid}:params-answers", f"{sid}:estop-release", f"{sid}:study"]
            policies.append({"id": f"{sid}:policy", "subjects": [x["id"] for x in subs],
                             "rules": [read_id, f"{rig}:subscribe", *estop, *own]})
    if spec.admins:
        everything = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                      "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"]
        rules.append(_rule("admin:all", everything, ["**", "lbg/*/@alive/**"], ["ingress", "egress"]))
        for i, m in enumerate(spec.admins):
            sid = f"admin:{i}"
            subs = _subjects(sid, m)
            subjects.extend(subs)
            policies.append({"id": f"{sid}:policy", "subjects": [x["id"] for x in subs], "rules": ["admin:all"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def dev_spec(rig: str = "rig1", *, certificates: bool = True, users: bool = True) -> AclSpec:
    """The policy of the shipped security profiles: the identities ``lbg-net certs
    init`` makes (``operator.<rig>`` ...) and the users of ``configs/security/users.txt``."""
    services = {host: catalog.host_services(host) for host in catalog.HOSTS}
    services["monitor"] = ("monitor", *services["monitor"])  # lbg-net tools join as "monitor"
    services[EXPERIMENTER] = ()
    members = tuple(
        Member(role, cert_common_names=(f"{role}.{rig}",) if certificates else (),
               usernames=(f"{role}-{rig}",) if users else (), services=services[role])
        for role in ("operator", "compute", "robot", "monitor", EXPERIMENTER)
    )
    return AclSpec(rigs=(RigPolicy(rig, members),))


if __name__ == "__main__":  # python -m lbg_net.security.acl [RIG] > configs/security/acl_<rig>.yaml
    import sys

    import yaml

    rig = sys.argv[1] if len(sys.argv) > 1 else "rig1"
    print(f"# Generated by lbg_net.security.acl.build_acl(dev_spec({rig!r})); regenerate, do not edit by hand:\n"
          f"#   python -m lbg_net.security.acl {rig} > configs/security/acl_{rig}.yaml\n"
          f"# Zenoh access_control for {rig}: default deny; operator station publishes wheel/teleop (drive),\n"
          f"# compute host guidance/inference (impedance), robot host robot (state, ultrasonic);\n"
          f"# only the experimenter queries live parameters (lbg/{rig}/@param/**), releases an e-stop and\n"
          f"# publishes the study trial markers (lbg/{rig}/study/trial);\n"
          f"# every member may engage it (lbg/{rig}/estop/engage).")
    print(yaml.safe_dump(build_acl(dev_spec(rig)), sort_keys=False, width=120), end="")
