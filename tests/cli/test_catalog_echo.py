"""`lbg-net echo` shows every message type of the catalog (enumerated from the registry):
each type is on some key `echo` knows (so `lbg-net echo KEY` decodes it with its class),
and a live loopback bus carrying a message of every type on its key is echoed, through
the real CLI entry point, as JSON equal to the messages sent and as `name=value` text of
every field."""

from __future__ import annotations

import json
import threading

import pytest

from lbg_net.bus.discovery import RUNTIME_ENV
from lbg_net.bus.transport import Bus, open_session
from lbg_net.bus.wire import json_fields
from lbg_net.cli import main
from lbg_net.commands.introspect import known_keys
from lbg_net.testing import catalog, catalog_samples, connector_config, listener_config

N = 3  # messages of each type


def key_for(cls) -> str:
    return min(k for k, c in known_keys("rig1").items() if c is cls)


@pytest.mark.parametrize("cls", catalog(), ids=lambda c: c.__name__)
def test_every_type_is_on_a_key_echo_knows(cls):
    assert any(c is cls for c in known_keys("rig1").values()), f"no key of {cls.__name__} in known_keys"


@pytest.fixture
def every_type(tmp_path, monkeypatch):
    """A loopback bus publishing N messages of every catalog type on its key, round after
    round (queued, not dropped), until the test ends: (endpoint, key -> seq -> message)."""
    monkeypatch.setenv(RUNTIME_ENV, str(tmp_path / "run"))
    monkeypatch.delenv("LBG_ZENOH_HUB", raising=False)
    cfg, endpoint = listener_config()
    hub = open_session(cfg)
    bus = Bus(open_session(connector_config(endpoint)), "rig1")
    sent = {key_for(cls): {msg.seq: msg for msg in catalog_samples(cls, n=N)} for cls in catalog()}
    import zenoh

    pubs = {k: bus.session.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK) for k in sent}
    stop = threading.Event()

    def run():
        from lbg_net.bus.messages import encode

        while not stop.wait(0.01):
            for key, msgs in sent.items():
                for msg in msgs.values():
                    pubs[key].put(encode(msg))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    yield endpoint, sent
    stop.set()
    thread.join(5)
    bus.close()
    hub.close()


def test_echo_prints_every_type(every_type, capsys):
    endpoint, sent = every_type
    total = sum(len(v) for v in sent.values())
    # two rounds' worth: whatever round the subscription starts in, one whole round is in it
    assert main(["echo", "**", "--json", "--count", str(2 * total), "--connect", endpoint, "--rig", "rig1"]) == 0
    captured = capsys.readouterr()
    assert "invalid" not in captured.err
    lines = [json.loads(line) for line in captured.out.splitlines()]
    assert len(lines) == 2 * total
    for line in lines:
        msg = sent[line["key"]][line["seq"]]
        assert line == {"key": line["key"], **json_fields(msg)}
    assert {line["key"] for line in lines} == set(sent)

    assert main(["echo", "**", "--count", str(2 * total), "--connect", endpoint, "--rig", "rig1"]) == 0
    text = capsys.readouterr().out.splitlines()
    assert {line.split(" ", 1)[0] for line in text} == set(sent)
    for line in text:
        key, body = line.split(" ", 1)
        names = [part.split("=", 1)[0] for part in body.split(" ") if "=" in part]
        fields = list(next(iter(sent[key].values())).__dict__)
        assert names[: 2] == ["seq", "stamp_s"] and set(fields) <= set(names), (key, names)
