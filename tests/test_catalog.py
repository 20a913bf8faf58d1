"""The service catalog is the one declaration of each service: the registries, the ACL
tables and docs/topics.md are derived from it, and each service module uses exactly the
topics its declaration names."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from lbg_net.bus import catalog, messages
from lbg_net.bus.config import ServiceEntry
from lbg_net.bus.registry import DRIVERS, SERVICES
from lbg_net.errors import ConfigError
from lbg_net.security.acl import ROLE_SEGMENTS, build_acl, dev_spec
from lbg_net.services import resolve_service

ROOT = Path(__file__).resolve().parents[1]
TOPIC_NAMES = {name for name, value in vars(messages).items() if isinstance(value, messages.Topic)}


def used_topics(module_file: Path) -> tuple[set[str], set[str]]:
    """Names of the topic constants a module passes to ``publisher(...)`` / ``subscriber(...)``."""
    pubs, subs = set(), set()
    for node in ast.walk(ast.parse(module_file.read_text())):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Name) and arg.id in TOPIC_NAMES:
                {"publisher": pubs, "subscriber": subs}.get(node.func.attr, set()).add(arg.id)
    return pubs, subs


@pytest.mark.parametrize("spec", catalog.SPECS, ids=lambda s: s.kind)
def test_each_service_uses_the_topics_it_declares(spec):
    module, _, cls = spec.target.partition(":")
    path = ROOT / "services" / (module.rsplit(".", 1)[1] + ".py")
    pubs, subs = used_topics(path)
    declared = lambda topics: {n for n in TOPIC_NAMES if getattr(messages, n) in topics}  # noqa: E731
    assert pubs == declared(spec.publishes)
    # subscriptions made through a loop variable or a table are not seen here: the seen ones must be declared
    assert subs <= declared(spec.subscribes)
    assert SERVICES.load(spec.kind).KIND == spec.kind  # the class names its own declaration


def test_one_name_per_device_role():
    roles = {s.kind for s in catalog.SPECS if s.drivers}
    assert roles == set(DRIVERS) == {"wheel", "phantom", "robot"}
    for role in roles:
        spec = catalog.spec(role)
        assert spec.segment == role and all(t.service == role for t in spec.publishes)
        assert role in ROLE_SEGMENTS[spec.host]


def test_acl_tables_follow_the_catalog():
    assert ROLE_SEGMENTS == {"operator": ("phantom", "teleop", "wheel"), "compute": ("guidance", "inference"),
                             "robot": ("robot",), "monitor": ()}
    acl = build_acl(dev_spec("rig1"))
    puts = {tuple(r["key_exprs"]) for r in acl["rules"] if r["id"].endswith(":publish")}
    assert ("lbg/rig1/guidance/**", "lbg/rig1/inference/**") in puts
    shipped = (ROOT / "configs" / "security" / "acl_rig1.yaml").read_text()
    generated = subprocess.run([sys.executable, "-m", "lbg_net.security.acl", "rig1"], capture_output=True,
                               text=True, check=True).stdout
    assert shipped == generated, "regenerate: python -m lbg_net.security.acl rig1 > configs/security/acl_rig1.yaml"


def test_docs_topic_table_is_generated_from_the_catalog():
    doc = (ROOT / "docs" / "topics.md").read_text()
    generated = subprocess.run([sys.executable, "-m", "lbg_net.bus.catalog"], capture_output=True, text=True,
                               check=True).stdout
    assert doc == generated, "regenerate: python -m lbg_net.bus.catalog > docs/topics.md"
    assert "`guidance/impedance/steer`" in doc and "`wheel_guidance`" in doc


@pytest.mark.parametrize("old,new", [("wheel_pedal", "wheel"), ("dani", "robot"), ("guidance", "wheel_guidance")])
def test_an_old_kind_names_its_new_name(old, new):
    with pytest.raises(ConfigError, match=f"renamed to {new}"):
        resolve_service(ServiceEntry(kind=old), file="setup.yaml", key="services.x")


def test_stylus_guidance_params_are_checked_at_load():
    # a typo in the stylus params stops load_setup (it used to pass until the child process ran)
    with pytest.raises(ConfigError, match="segments_afterr"):
        resolve_service(ServiceEntry(kind="stylus_guidance", params={"stylus": {"segments_afterr": 3}}),
                        file="setup.yaml", key="services.guidance")
