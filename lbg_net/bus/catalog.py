"""The service catalog: one declaration per service kind, from which the service and
driver registries, the access-control tables and the topic table of docs/topics.md
are derived.

A device role has one name everywhere: its service ``kind``, its driver registry, its
bus segment (``lbg/<rig>/<segment>/...``) and the ACL. Classes are named as
``"module:Class"`` strings, so reading the catalog imports no service or driver.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from lbg_net.bus.messages import (DRIVE, ESTOP_ENGAGE, ESTOP_RELEASE, IMPEDANCE_PEDAL, IMPEDANCE_STEER,
                                  IMPEDANCE_STYLUS, PHANTOM_ESTOP, ROBOT_ESTOP, ROBOT_STATE, ROBOT_TRUTH, SETPOINTS, SIMILARITY,
                                  STUDY_TRIAL, STYLUS_STATE, TELEOP_ESTOP, ULTRASONIC, WHEEL_ESTOP, WHEEL_STATE,
                                  Topic)

#: the identities of a secured rig (see lbg_net.security.acl)
Host = Literal["operator", "compute", "robot", "monitor"]
HOSTS: tuple[str, ...] = ("operator", "compute", "robot", "monitor")


@dataclass(frozen=True)
class ServiceSpec:
    """One service kind.

    ``segment`` is the bus segment of its health (and of the topics it publishes);
    ``drivers`` names the device drivers of a device role (the role's name is the
    kind); ``host`` is the identity that runs it on a secured rig (None: tools for
    tests and benchmarks, never granted anything by the ACL)."""

    kind: str
    target: str
    summary: str
    host: Host | None
    segment: str
    publishes: tuple[Topic, ...] = ()
    subscribes: tuple[Topic, ...] = ()
    drivers: Mapping[str, str] = field(default_factory=dict)

    @property
    def role(self) -> str | None:
        """The device role whose driver this service opens (its kind), or None."""
        return self.kind if self.drivers else None


_DEV = "lbg_net.devices"
#: what every output service subscribes for its e-stop latch (lbg_net.bus.estop)
_ESTOP = (ESTOP_ENGAGE, ESTOP_RELEASE)
_SVC = "lbg_net.services"
SPECS: tuple[ServiceSpec, ...] = (
    ServiceSpec("wheel", f"{_SVC}.wheel:WheelPedalService",
                "haptic steering wheel and gas pedal: state at 500 Hz, renders impedance commands locally",
                "operator", "wheel", publishes=(WHEEL_STATE, WHEEL_ESTOP),
                # the robot (its true body where a simulator publishes one) and study trial
                # markers: the simulated operator's eyes and ears
                subscribes=(IMPEDANCE_STEER, IMPEDANCE_PEDAL, ROBOT_STATE, ROBOT_TRUTH, STUDY_TRIAL, *_ESTOP),
                drivers={"sim": f"{_DEV}.wheel.sim:SimWheelPedal", "can": f"{_DEV}.wheel.can:CanWheelPedal",
                         "can_sim": f"{_DEV}.wheel.can:SimEcuWheelPedal",
                         "evdev": f"{_DEV}.wheel.evdev:EvdevWheelPedal"}),
    ServiceSpec("phantom", f"{_SVC}.phantom:PhantomService",
                "haptic stylus (Phantom Omni / Touch): state at 1 kHz, renders path guidance locally",
                "operator", "phantom", publishes=(STYLUS_STATE, PHANTOM_ESTOP), subscribes=(IMPEDANCE_STYLUS, *_ESTOP),
                drivers={"sim": f"{_DEV}.phantom.sim:SimStylus",
                         "openhaptics": f"{_DEV}.phantom.openhaptics:OpenHapticsStylus"}),
    ServiceSpec("teleop", f"{_SVC}.teleop:TeleopService",
                "steering/pedal angles -> drive commands (50 Hz)",
                "operator", "teleop", publishes=(DRIVE, TELEOP_ESTOP), subscribes=(WHEEL_STATE, *_ESTOP)),
    ServiceSpec("robot", f"{_SVC}.robot:RobotProxyService",
                "robot proxy: owns robot safety (deadman, limits, liveliness), robot state and ultrasonic",
                "robot", "robot", publishes=(ROBOT_STATE, ROBOT_TRUTH, ULTRASONIC, ROBOT_ESTOP), subscribes=(DRIVE, *_ESTOP),
                drivers={"sim": f"{_DEV}.robot.sim:SimRobotLink", "udp": f"{_DEV}.robot.udp:UdpRobotLink",
                         "ros2": f"{_DEV}.robot.ros2:Ros2RobotLink"}),
    ServiceSpec("inference", f"{_SVC}.inference:InferenceService",
                "skill models -> similarity, gains and set-points per rig (50 Hz)",
                "compute", "inference", publishes=(SIMILARITY, SETPOINTS),
                subscribes=(WHEEL_STATE, STYLUS_STATE, ROBOT_STATE, ULTRASONIC)),
    ServiceSpec("wheel_guidance", f"{_SVC}.wheel_guidance:WheelGuidanceService",
                "chapter 4 guidance: similarity, set-points and obstacle -> wheel/pedal impedance commands",
                "compute", "guidance", publishes=(IMPEDANCE_STEER, IMPEDANCE_PEDAL),
                subscribes=(SIMILARITY, SETPOINTS, WHEEL_STATE, ULTRASONIC, ROBOT_STATE)),
    ServiceSpec("stylus_guidance", f"{_SVC}.stylus_guidance:StylusGuidanceService",
                "chapter 2 guidance: similarity and tool position -> stylus path impedance commands",
                "compute", "guidance", publishes=(IMPEDANCE_STYLUS,), subscribes=(SIMILARITY, STYLUS_STATE)),
    ServiceSpec("recorder", f"{_SVC}.recorder:RecorderService", "every sample of lbg/** into an MCAP file",
                "monitor", "recorder"),
    ServiceSpec("viewer", f"{_SVC}.viewer:ViewerService", "live telemetry of one rig in Rerun",
                "monitor", "viewer"),
    ServiceSpec("echo", f"{_SVC}.echo:EchoService", "answers each wheel state with a command (benchmarks)",
                None, "echo", publishes=(IMPEDANCE_STEER,), subscribes=(WHEEL_STATE,)),
    ServiceSpec("sim_robot", f"{_SVC}.sim_robot:SimRobotService",
                "the robot side of the DaNI UDP protocol, simulated", None, "sim_robot"),
    ServiceSpec("sim_ros2_robot", f"{_SVC}.sim_ros2_robot:SimRos2RobotService",
                "a stand-in ROS 2 robot over rmw_zenoh (cmd_vel in; odom, scan out), simulated", None,
                "sim_ros2_robot"),
)
BY_KIND: dict[str, ServiceSpec] = {s.kind: s for s in SPECS}
#: kinds renamed for one name per device role; configs naming the old ones get a hint
RENAMED: dict[str, str] = {"wheel_pedal": "wheel", "dani": "robot", "guidance": "wheel_guidance or stylus_guidance"}


def spec(kind: str) -> ServiceSpec:
    try:
        return BY_KIND[kind]
    except KeyError:
        hint = f" (renamed to {RENAMED[kind]})" if kind in RENAMED else ""
        raise KeyError(f"unknown service kind {kind!r}{hint}") from None


def publish_segments(host: str) -> tuple[str, ...]:
    """Bus segments that ``host``'s services publish topics on (its ACL put rights)."""
    return tuple(sorted({t.service for s in SPECS if s.host == host for t in s.publishes}))


def host_services(host: str) -> tuple[str, ...]:
    """The conventional service names (= segments) that ``host`` runs, for liveliness rights."""
    return tuple(sorted({s.segment for s in SPECS if s.host == host}))


def topic_table() -> str:
    """The Markdown table of every topic: key, message, QoS, publisher and subscribers."""
    rows = ["| key (`lbg/<rig>/...`) | message | QoS | published by | subscribed by |",
            "|---|---|---|---|---|"]
    topics: dict[str, Topic] = {}
    for s in SPECS:
        for t in s.publishes + s.subscribes:
            if t is not STUDY_TRIAL:   # published by a tool, not a service: its own row below
                topics.setdefault(f"{t.service}/{t.name}", t)
    for k in sorted(topics):
        t = topics[k]
        pubs = ", ".join(f"`{s.kind}`" for s in SPECS if t in s.publishes)
        subs = ", ".join(f"`{s.kind}`" for s in SPECS if t in s.subscribes)
        qos = "control (express, real-time, drop)" if t.control else "data (queued)"
        rows.append(f"| `{k}` | `{t.message.__name__}` | {qos} | {pubs} | {subs} |")
    rows.append("| `<segment>/health` | `Health` | data (queued) | every service | `lbg-net` tools |")
    rows.append("| `study/trial` | `StudyTrial` | data (queued) | `lbg-net study run` (live executor: trial "
                "start/end/aborted markers, docs/studies.md) | `recorder`"
                + "".join(f", `{s.kind}` (the simulated operator's cue)" for s in SPECS if STUDY_TRIAL in s.subscribes)
                + " |")
    rows.append("| `<segment>/param` | `ParamChange` | data (queued) | every service, on a live parameter change "
                "(docs/parameters.md) | `recorder` |")
    return "\n".join(rows)


def service_table() -> str:
    """The Markdown table of every service kind: host, segment, drivers, summary."""
    rows = ["| kind | runs on | segment | drivers | what it does |", "|---|---|---|---|---|"]
    for s in SPECS:
        drivers = ", ".join(f"`{d}`" for d in s.drivers) or "-"
        rows.append(f"| `{s.kind}` | {s.host or 'tests/benchmarks'} | `{s.segment}` | {drivers} | {s.summary} |")
    return "\n".join(rows)


if __name__ == "__main__":  # python -m lbg_net.bus.catalog > docs/topics.md
    print("# Services and topics\n\nGenerated from `lbg_net/bus/catalog.py`; regenerate, do not edit by hand:\n"
          "`python -m lbg_net.bus.catalog > docs/topics.md`\n\n## Services\n\n" + service_table()
          + "\n\n## Topics\n\n" + topic_table())
