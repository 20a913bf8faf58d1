"""Property-based tests of the config loader: arbitrary data gives a SessionConfig /
SetupConfig or a ConfigError naming the key, never another exception; arbitrary text
gives parsed YAML or a ConfigError naming the file."""

import dataclasses

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lbg_net.bus.config import ServiceEntry, SessionConfig, SetupConfig, build, load_yaml
from lbg_net.errors import ConfigError

SLOW_OK = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]  # the CI machine is busy

_scalar = st.one_of(st.none(), st.booleans(), st.integers(-10, 10**7), st.floats(), st.text(max_size=12))
_value = st.recursive(_scalar, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8),
                                                                                             inner, max_size=3),
                      max_leaves=6)
SESSION_KEYS = [f.name for f in dataclasses.fields(SessionConfig)]


@given(st.dictionaries(st.sampled_from(SESSION_KEYS + ["bogus", "lease"]), _value, max_size=5))
@settings(max_examples=500, deadline=None, suppress_health_check=SLOW_OK)
def test_session_config_builds_or_names_the_key(data):
    try:
        cfg = build(SessionConfig, data, file="s.yaml", key="session")
    except ConfigError as exc:
        assert exc.file == "s.yaml"
        assert exc.key is not None and exc.key.startswith("session")
    else:
        assert cfg.lease_ms > 0 and cfg.max_message_size > 0 and cfg.keep_alive > 0
        assert isinstance(cfg.listen, tuple) and all(isinstance(e, str) for e in cfg.listen)


@given(st.integers(-5, 10**6), st.integers(-5, 10**9))
def test_numeric_limits_are_enforced(lease, size):
    data = {"lease_ms": lease, "max_message_size": size}
    try:
        cfg = build(SessionConfig, data, file="s.yaml", key="session")
    except ConfigError as exc:
        assert lease <= 0 or size <= 0
        assert "must be > 0" in str(exc)
    else:
        assert (cfg.lease_ms, cfg.max_message_size) == (lease, size)


@given(st.dictionaries(st.sampled_from(["rig", "services", "session", "hub", "extra"]), _value, max_size=4))
@settings(max_examples=300, deadline=None, suppress_health_check=SLOW_OK)
def test_setup_builds_or_names_the_problem(data):
    try:
        setup = build(SetupConfig, data, file="x.yaml")
    except ConfigError as exc:
        assert exc.file == "x.yaml"
    else:
        assert isinstance(setup.rig, str)
        assert all(isinstance(e, ServiceEntry) for e in setup.services.values())


@given(st.text(max_size=200))
@settings(max_examples=300, deadline=None, suppress_health_check=SLOW_OK)
def test_any_yaml_text_loads_or_names_the_file(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("y") / "f.yaml"
    path.write_text(text)
    try:
        load_yaml(path)
    except ConfigError as exc:
        assert exc.file == str(path)
