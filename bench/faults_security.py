"""Security pass figures: clients that must not reach the robot each try N drive
commands through a router with a security profile; a legitimate operator station
sends the same N as the baseline (all must arrive).

    python bench/faults_security.py --n 1000

Attackers per profile:
  mtls_acl:   no client certificate; a certificate from another CA; a valid
              certificate (same CA) that no access-control policy names ("outsider")
  usrpwd_acl: no credentials; a wrong password; a valid user the policy does not name
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from lbg_net.ops.launch import free_port
from lbg_net.security.certs import init_dev_pki
from lbg_net.security.profiles import (
    DEV_USERS,
    DeliveryCounter,
    client_session,
    router_session,
    try_drive_commands,
    write_users,
)
from lbg_net.bus.transport import zenoh_config


def scenarios(profile: str, pki: Path, other: Path, ep: str):
    if profile == "mtls_acl":
        return {
            "operator (baseline)": client_session(profile, pki, ep, "operator"),
            "no client certificate": client_session(profile, pki, ep, None, wait_for_router=False),
            "certificate from another CA": client_session(
                profile, other, ep, "operator", wait_for_router=False
            ),
            "authenticated, no policy": client_session(
                profile, pki, ep, "outsider", wait_for_router=False
            ),
        }
    return {
        "operator (baseline)": client_session(
            profile, pki, ep, user="operator-rig1", password=DEV_USERS["operator-rig1"]
        ),
        "no credentials": client_session(profile, pki, ep, wait_for_router=False),
        "wrong password": client_session(
            profile, pki, ep, user="operator-rig1", password="guess", wait_for_router=False
        ),
        "authenticated, no policy": client_session(
            profile, pki, ep, user="guest", password="guest-pw", wait_for_router=False
        ),
    }


def run(n: int) -> int:
    ok = True
    with tempfile.TemporaryDirectory(prefix="lbg-sec-") as tmp:
        pki = Path(tmp) / "pki"
        init_dev_pki(pki)
        other = Path(tmp) / "other"
        init_dev_pki(other, leaves={"operator": "operator.rig1"})
        users = write_users(Path(tmp) / "users.txt", {**DEV_USERS, "guest": "guest-pw"})
        print(f"{'profile':<12}{'client':<30}{'connected':>10}{'sent':>7}{'delivered':>11}")
        for profile in ("mtls_acl", "usrpwd_acl"):
            ep = f"tls/127.0.0.1:{free_port()}"
            router = zenoh.open(zenoh_config(router_session(profile, pki, ep, users_file=users)))
            robot_cfg = (
                client_session(profile, pki, ep, "robot")
                if profile == "mtls_acl"
                else client_session(
                    profile, pki, ep, user="robot-rig1", password=DEV_USERS["robot-rig1"]
                )
            )
            robot = DeliveryCounter(robot_cfg)
            time.sleep(0.3)
            try:
                for name, cfg in scenarios(profile, pki, other, ep).items():
                    got, connected = try_drive_commands(robot, cfg, n)
                    baseline = name.endswith("(baseline)")
                    ok &= (got == n) if baseline else (got == 0)
                    print(f"{profile:<12}{name:<30}{connected!s:>10}{n:>7}{got:>11}", flush=True)
            finally:
                robot.close()
                router.close()
    print("PASS" if ok else "FAIL", "(baseline must deliver all, every other client none)")
    return 0 if ok else 1


if __name__ == "__main__":
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--n", type=int, default=1000)
    sys.exit(run(p.parse_args().n))
