"""`lbg-net probe`: the real command line against the real drivers (simulated ones
answer; hardware ones fail here, with what the error means)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

from lbg_net.cli import main

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def probe(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["probe", *argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def write_setup(tmp_path, driver: str, device: str) -> str:
    path = tmp_path / "setup.yaml"
    path.write_text(textwrap.dedent(f"""\
        rig: probe
        services:
          wheel:
            kind: wheel
            driver: {driver}
            device: {device}
        """))
    return str(path)


def test_sim_wheel_pedal_answers(capsys):
    code, out, _ = probe(capsys, "wheel/sim")
    assert code == 0
    assert "wheel/sim: OK" in out and "SimWheelPedal: 50 samples" in out
    assert "fault 0x0" in out


def test_can_sim_runs_the_whole_can_path(capsys):
    code, out, _ = probe(capsys, "can_sim")
    assert code == 0
    assert "ECU_SteerState" in out and "ecu_state=READY" in out and "virtual:" in out


def test_can_sim_from_the_shipped_setup(capsys):
    code, out, _ = probe(capsys, "can_sim", "--config", str(CONFIGS / "sim_teleop_can.yaml"), "--service", "wheel")
    assert code == 0 and "ECU_Status" in out


def test_can_without_an_ecu_fails_with_the_meaning(capsys, tmp_path):
    cfg = write_setup(tmp_path, "can", "{bus: {interface: virtual, channel: lbg-probe-empty, bitrate: null},"
                                        " open_wait_s: 0.1}")
    code, out, err = probe(capsys, "can", "--config", cfg)
    assert code == 1 and out == ""
    assert "no frames from the ECU" in err and "virtual:lbg-probe-empty" in err


def test_evdev_with_no_device_fails_with_the_meaning(capsys, tmp_path):
    cfg = write_setup(tmp_path, "evdev", "{device: /dev/input/event-lbg-none}")
    code, _, err = probe(capsys, "evdev", "--config", cfg, "--service", "wheel")
    assert code == 1 and "no input device /dev/input/event-lbg-none" in err


def test_bad_arguments_exit_2(capsys, tmp_path):
    code, _, err = probe(capsys, "sim")
    assert code == 2 and "ambiguous" in err and "wheel/sim" in err
    code, _, err = probe(capsys, "nosuch")
    assert code == 2 and "not a driver" in err
    cfg = write_setup(tmp_path, "can_sim", "{}")
    code, _, err = probe(capsys, "can", "--config", cfg, "--service", "wheel")
    assert code == 2 and "uses driver wheel/can_sim" in err
    code, _, err = probe(capsys, "can", "--config", cfg, "--service", "nope")
    assert code == 2 and "no service 'nope'" in err
    code, _, err = probe(capsys, "can", "--config", cfg)
    assert code == 2 and "no service uses driver 'can'" in err
    bad = write_setup(tmp_path, "can", "{bus: {interface: socketkan}}")
    code, _, err = probe(capsys, "can", "--config", bad)
    assert code == 2 and "services.wheel.device.bus" in err and "socketkan" in err


def test_exit_status_of_the_command_line(tmp_path):
    cfg = write_setup(tmp_path, "evdev", "{device: /dev/input/event-lbg-none}")
    run = subprocess.run([sys.executable, "-m", "lbg_net.cli", "probe", "evdev", "--config", cfg],
                         check=False, capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert run.stderr.startswith("lbg-net probe: wheel/evdev: no input device")
