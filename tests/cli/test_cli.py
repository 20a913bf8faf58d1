"""CLI manners: --version, help for every option with defaults shown, shipped setups by
bare name, --log-level and timestamped log lines, no LbgError as a traceback, the viz
hint, `lbg-net export` end to end with its progress bar."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from lbg_net.bus import messages as m
from lbg_net.cli import build_parser, main
from lbg_net.commands.setups import find_setup
from lbg_net.errors import ConfigError


def _run(*argv: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lbg_net.cli", *argv], capture_output=True, text=True,
                          timeout=120, env=env)


def test_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.strip() == f"lbg-net {version('lbg-net')}"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_every_option_has_help_and_shows_its_default():
    parser = build_parser()
    missing = []
    for name, sub in _subparsers(parser).items():
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            if not action.help:
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert not missing, f"options without help: {missing}"
    text = _subparsers(parser)["hz"].format_help()
    assert "(default: 5.0)" in text and "(default: None)" not in text
    assert "(default: ros2)" in _subparsers(parser)["export"].format_help()


def test_shipped_setups_by_bare_name(tmp_path):
    found = Path(find_setup("sim_teleop.yaml"))
    assert found.is_file() and found.parent.name == "configs" and find_setup("sim_teleop") == str(found)
    local = tmp_path / "mine.yaml"
    local.write_text("rig: x\n")
    assert find_setup(str(local)) == str(local)
    with pytest.raises(ConfigError, match="setup file not found: nosuch.yaml .*sim_teleop.yaml"):
        find_setup("nosuch.yaml")


def test_study_protocols_by_bare_name(tmp_path, capsys):
    """`lbg-net study plan|run|report` find a shipped protocol (configs/studies) by its name,
    as `launch` finds a setup; a name found nowhere is an error naming it and the folders searched."""
    shipped = Path(__file__).resolve().parents[2] / "configs" / "studies" / "ch4_small.yaml"
    by_path = _run("study", "plan", str(shipped))
    assert by_path.returncode == 0 and "\nS01: order " in by_path.stdout
    by_name = _run("study", "plan", "ch4_small.yaml")
    assert (by_name.returncode, by_name.stdout) == (0, by_path.stdout), by_name.stderr
    assert main(["study", "plan", "ch4_small"]) == 0 and capsys.readouterr().out == by_path.stdout
    # run and report: found and loaded (the protocol has 20 subjects; the store is empty)
    assert main(["study", "run", "ch4_small.yaml", "--simulated-subjects", "99", "--out", str(tmp_path)]) == 2
    assert "must be 1..20 (the protocol's subjects)" in capsys.readouterr().err
    assert main(["study", "report", "ch4_small.yaml", "--out", str(tmp_path)]) == 2
    assert f"no finished test trials in {tmp_path}" in capsys.readouterr().err
    for verb, *options in (("plan",), ("run", "--simulated-subjects", "1", "--out", str(tmp_path)),
                           ("report", "--out", str(tmp_path))):
        assert main(["study", verb, "nosuch.yaml", *options]) == 2
        err = capsys.readouterr().err
        assert f"study protocol file not found: nosuch.yaml (searched: {Path.cwd()}, {shipped.parent}; " in err
        assert "ch4_small.yaml" in err and "Traceback" not in err


def test_launch_by_bare_name_and_errors_without_traceback():
    out = _run("launch", "sim_teleop.yaml", "--only", "nosuch")
    # the setup was found (the error is about --only, naming the shipped file)
    assert out.returncode == 2 and "no service 'nosuch'" in out.stderr and "sim_teleop.yaml" in out.stderr
    out = _run("launch", "nosuch.yaml")
    assert out.returncode == 2 and "setup file not found: nosuch.yaml" in out.stderr
    assert "Traceback" not in out.stderr


def test_lbg_errors_are_printed_not_raised(tmp_path, capsys):
    assert main(["export", str(tmp_path / "missing.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lbg-net export: ") and "file not found" in err


def test_log_lines_carry_timestamps_and_the_level_is_inherited():
    code = ("import logging, os; from lbg_net.logsetup import setup_logging; setup_logging(); "
            "logging.getLogger('lbg_net.x').debug('hello'); print(os.environ.get('LBG_LOG'))")
    env = dict(os.environ, LBG_LOG="DEBUG")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert re.match(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3} DEBUG lbg_net\.x: hello$", out.stderr.strip())
    # --log-level sets LBG_LOG for this process (and so for the services it launches)
    env.pop("LBG_LOG")
    probe = _run("--log-level", "warning", "status", "--connect", "tcp/127.0.0.1:9", env=env)
    assert probe.returncode == 2 and "Traceback" not in probe.stderr


def test_view_without_the_viz_extra_prints_the_hint():
    code = "import sys; sys.modules['rerun'] = None; from lbg_net.cli import main; sys.exit(main(['view', 'x.mcap']))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "pip install 'lbg-net[viz]'" in out.stderr and "Traceback" not in out.stderr


def _small_recording(path: Path, n: int = 30) -> Path:
    from lbg_net.record.schema import envelope
    from lbg_net.record.writer import McapLog, WriterOptions

    log = McapLog(path, WriterOptions(chunk_size=1024), {})
    for i in range(n):
        p = m.encode(m.DriveCommand(seq=i, stamp_s=1.0 + i, linear_m_s=0.1, angular_rad_s=0.0))
        log.write("lbg/rig1/teleop/drive", p, 10**18 + i * 10**7, envelope(p), 10**18 + i * 10**7)
        log.flush()
    log.finish({})
    return path


@pytest.mark.smoke
def test_export_command_end_to_end(tmp_path):
    src = _small_recording(tmp_path / "s.mcap")
    out = _run("export", str(src), "--format", "json")
    assert out.returncode == 0, out.stderr
    assert "exported 30 of 30 messages" in out.stdout and (tmp_path / "s.json.mcap").is_file()
    assert "export" in out.stderr and "30/30" in out.stderr  # the progress bar
    again = _run("export", str(src), "--format", "json", "-q")
    assert again.returncode == 2 and "exists (pass --force" in again.stderr and again.stdout == ""
    assert _run("export", str(src), "--format", "json", "-q", "--force").returncode == 0
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    damaged = _run("export", str(cut), "--format", "csv", "-q")
    assert damaged.returncode == 1 and "damaged" in damaged.stdout and "lbg-net recover" in damaged.stderr
    rows = (tmp_path / "cut_csv" / "lbg.rig1.teleop.drive.csv").read_text().splitlines()
    assert 1 < len(rows) < 31  # header + the readable part


def test_progress_bar_callbacks(capsys):
    from lbg_net.commands.progress import bar

    with bar(desc="trials", quiet=False) as p:
        for i in range(1, 5):
            p.report(i, 4, f"trial {i}")
    err = capsys.readouterr().err
    assert "trials" in err and "4/4" in err and "trial 4" in err
    with bar(desc="quiet", quiet=True) as p:
        p.report(1, 2)
        p.step()
    assert capsys.readouterr().err == ""
