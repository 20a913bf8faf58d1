"""Reading back, damaged files and recovery, without a bus: files written by the
recorder's own writer, then truncated, bit-flipped, or not MCAP at all."""

from __future__ import annotations

import json

import pytest

from lbg_net.cli import main as cli
from lbg_net.bus.messages import WheelPedalState, decode, encode
from lbg_net.record.reader import RecordingError, RecordingReader
from lbg_net.record.recover import recover
from lbg_net.record.schema import envelope
from lbg_net.record.writer import McapLog, WriterOptions

N_CHUNKS, PER_CHUNK = 20, 25


def _write(path, messages, *, finish=True):
    """20 chunks of 25 wheel states (+1 drive each chunk), log times 1 ms apart."""
    log = McapLog(path, WriterOptions(compression="zstd"), {"operator": "ann", "world": ""})
    sent = []
    for c in range(N_CHUNKS):
        for k in range(PER_CHUNK):
            i = c * PER_CHUNK + k
            m = messages["wheel_state"](i, 100.0 + i * 1e-3)
            log.write(
                "lbg/rig1/wheel/state",
                encode(m),
                1_000_000_000 + i * 1_000_000,
                envelope(encode(m)),
            )
            sent.append(m)
        d = messages["drive"](c, 100.0 + c * 0.025)
        log.write(
            "lbg/rig1/teleop/drive",
            encode(d),
            1_000_000_000 + (c * PER_CHUNK + PER_CHUNK - 1) * 1_000_000,
            envelope(encode(d)),
        )
        log.flush()  # one chunk
    if finish:
        log.finish({"reason": "stopped"})
    else:
        log.sink.close()
    return sent


def _wheel(reader):
    return [decode(m.data) for m in reader.messages() if m.channel.topic == "lbg/rig1/wheel/state"]


def test_roundtrip_and_info(tmp_path, messages, capsys):
    path = tmp_path / "a.mcap"
    sent = _write(path, messages)
    reader = RecordingReader(path)
    assert _wheel(reader) == sent
    assert reader.finalised and reader.damage is None
    assert {c.topic: c.count for c in reader.channels.values()} == {
        "lbg/rig1/wheel/state": N_CHUNKS * PER_CHUNK,
        "lbg/rig1/teleop/drive": N_CHUNKS,
    }
    assert cli(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert (
        "lbg/rig1/wheel/state" in out
        and f"lbg.WheelPedalState v{WheelPedalState.VERSION}" in out
        and str(N_CHUNKS * PER_CHUNK) in out
    )
    assert "0.499 s" in out  # 500 messages 1 ms apart
    assert "ann" in out


def test_not_mcap_empty_missing(tmp_path, capsys):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"hello, this is not a recording at all")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        RecordingReader(bad)
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        RecordingReader(tmp_path / "e.mcap")
    with pytest.raises(RecordingError, match="not found"):
        RecordingReader(tmp_path / "nope.mcap")
    assert cli(["info", str(bad)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert cli(["recover", str(bad)]) == 2
    assert "nothing to save" in capsys.readouterr().err


@pytest.mark.parametrize("cut", [0.37, 0.5, 0.93])
def test_truncated_file_is_read_up_to_damage_and_recovered(tmp_path, messages, cut, capsys):
    full = tmp_path / "full.mcap"
    sent = _write(full, messages)
    data = full.read_bytes()
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(data[: int(len(data) * cut)])
    reader = RecordingReader(torn)
    got = _wheel(reader)
    assert not reader.finalised and reader.damage is not None
    # whole chunks only, as a prefix of what was written
    assert got == sent[: len(got)] and len(got) % PER_CHUNK == 0
    assert len(got) >= int(N_CHUNKS * cut - 2) * PER_CHUNK
    assert cli(["info", str(torn)]) == 1
    assert "recover" in capsys.readouterr().err
    out = tmp_path / "fixed.mcap"
    assert cli(["recover", str(torn), "-o", str(out)]) == 0
    assert f"saved {len(got) + len(got) // PER_CHUNK} messages" in capsys.readouterr().out
    fixed = RecordingReader(out)
    assert _wheel(fixed) == got
    assert fixed.finalised and fixed.damage is None
    assert fixed.session["operator"] == "ann"  # the manifest comes along
    assert "torn.mcap" in fixed.metadata["lbg.recovered"]["source"]


def test_unfinalised_file_recovers_everything(tmp_path, messages):
    path = tmp_path / "killed.mcap"
    sent = _write(path, messages, finish=False)
    report = recover(path)
    assert report.output == tmp_path / "killed.recovered.mcap"
    assert not report.was_finalised and "footer" in report.damage
    assert _wheel(RecordingReader(report.output)) == sent


def test_bit_flip_inside_a_chunk_is_caught_by_crc(tmp_path, messages):
    path = tmp_path / "flip.mcap"
    sent = _write(path, messages)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x40
    path.write_bytes(bytes(data))
    reader = RecordingReader(path)
    got = _wheel(reader)
    assert reader.damage is not None
    assert got == sent[: len(got)] and len(got) < len(sent)
    report = recover(path, tmp_path / "out.mcap")
    assert report.damage and report.messages == len(got) + len(got) // PER_CHUNK


def test_recover_refuses_to_overwrite_source(tmp_path, messages):
    path = tmp_path / "a.mcap"
    _write(path, messages)
    with pytest.raises(RecordingError, match="must not overwrite"):
        recover(path, path)


def test_channel_schema_is_json_schema_of_the_layout(tmp_path, messages):
    path = tmp_path / "a.mcap"
    _write(path, messages)
    reader = RecordingReader(path)
    reader.scan()
    name, enc, data = next(iter(reader.schemas.values()))
    spec = json.loads(data)
    assert enc == "jsonschema" and spec["title"] == name
    titles = [it["title"] for it in spec["prefixItems"]]
    assert titles[:4] == ["schema", "version", "seq", "stamp_s"]
    if name == "lbg.WheelPedalState":
        assert (
            "steer_rad" in titles
            and spec["prefixItems"][titles.index("steer_rad")]["maximum"] == 10.0
        )


def test_every_truncation_point_gives_a_prefix_and_a_damage_report(tmp_path, messages):
    full = tmp_path / "full.mcap"
    sent = _write(full, messages)
    data = full.read_bytes()
    torn = tmp_path / "torn.mcap"
    for cut in range(9, len(data) - 1, 613):
        torn.write_bytes(data[:cut])
        reader = RecordingReader(torn)
        got = _wheel(reader)
        assert got == sent[: len(got)], f"cut at {cut}"
        assert reader.damage is not None and reader.damage.offset <= cut, f"cut at {cut}"
        assert not reader.finalised
