"""What an lbg message's ROS 2 export must hold, written out field by field (not through
the mapping code), and a rosbags typestore built only from an exported file's own schemas:
shared by the export tests of a recorded session and of the whole catalog."""

from __future__ import annotations

import json
import math
from pathlib import Path

from mcap.reader import make_reader

from lbg_net.bus import messages as m
from lbg_net.bus.wire import json_fields


def _stamp(h, ns):
    assert (h.stamp.sec, h.stamp.nanosec) == divmod(ns, 10**9)


def check_ros(msg: m.Message, main, extras, ns: int) -> None:
    """The ROS 2 message(s) of ``msg``, written out field by field (not through the mapping code)."""
    if hasattr(main, "fields_json"):  # the generic fallback: lbg_msgs/msg/LbgMessage
        _stamp(main.header, ns)
        assert extras is None
        assert (main.schema, main.version, main.seq, main.stamp_s) == (msg.SCHEMA, msg.VERSION, msg.seq, msg.stamp_s)
        assert json.loads(main.fields_json) == json_fields(msg)
    elif isinstance(msg, m.WheelPedalState):
        _stamp(main.header, ns)
        assert list(main.name) == ["steer", "pedal"]
        assert list(main.position) == [msg.steer_rad, msg.pedal_rad]
        assert list(main.velocity) == [msg.steer_rate_rad_s, msg.pedal_rate_rad_s]
        assert list(main.effort) == [msg.steer_torque_nm, msg.pedal_torque_nm]
        assert (extras.seq, extras.stamp_s, extras.fault, extras.steer_tank_j, extras.pedal_tank_j) == (
            msg.seq, msg.stamp_s, msg.fault, msg.steer_tank_j, msg.pedal_tank_j)
    elif isinstance(msg, m.StylusState):
        assert list(main.name) == ["x", "y", "z"][: len(msg.position_m)] and main.header.frame_id == "phantom"
        assert list(main.position) == list(msg.position_m) and list(main.velocity) == list(msg.velocity_m_s)
        assert list(main.effort) == list(msg.force_n)
        assert (extras.seq, extras.stamp_s, extras.buttons, extras.fault, extras.tank_j) == (
            msg.seq, msg.stamp_s, msg.buttons, msg.fault, msg.tank_j)
    elif isinstance(msg, m.RobotState):
        _stamp(main.header, ns)
        assert (main.header.frame_id, main.child_frame_id) == ("odom", "base_link")
        p, q = main.pose.pose.position, main.pose.pose.orientation
        assert (p.x, p.y, p.z) == (msg.x_m, msg.y_m, 0.0)
        assert math.isclose(2 * math.atan2(q.z, q.w), math.remainder(msg.heading_rad, 2 * math.pi), abs_tol=1e-12) \
            or math.isclose(abs(2 * math.atan2(q.z, q.w) - math.remainder(msg.heading_rad, 2 * math.pi)), 2 * math.pi)
        assert (q.x, q.y) == (0.0, 0.0) and math.isclose(q.z ** 2 + q.w ** 2, 1.0)
        tw = main.twist.twist
        assert (tw.linear.x, tw.linear.y, tw.angular.z) == (msg.linear_m_s, 0.0, msg.angular_rad_s)
        assert (extras.seq, extras.stamp_s, extras.heading_rad, extras.wheel_left_rad_s, extras.wheel_right_rad_s,
                extras.collision, extras.collisions, extras.finished, extras.stop_reason) == (
            msg.seq, msg.stamp_s, msg.heading_rad, msg.wheel_left_rad_s, msg.wheel_right_rad_s, msg.collision,
            msg.collisions, msg.finished, msg.stop_reason)
    elif isinstance(msg, m.UltrasonicReading):
        assert main.radiation_type == 0 and main.header.frame_id == "ultrasonic"
        f32 = lambda x: float(__import__("numpy").float32(x))  # noqa: E731 - Range is float32
        assert main.max_range == f32(msg.range_m)
        assert main.range == (f32(msg.distance_m) if msg.valid else math.inf)
        assert (extras.seq, extras.stamp_s, extras.distance_m, extras.angle_rad, extras.valid) == (
            msg.seq, msg.stamp_s, msg.distance_m, msg.angle_rad, msg.valid)
    elif isinstance(msg, m.DriveCommand):
        assert (main.linear.x, main.linear.y, main.linear.z) == (msg.linear_m_s, 0.0, 0.0)
        assert (main.angular.x, main.angular.y, main.angular.z) == (0.0, 0.0, msg.angular_rad_s)
        _stamp(extras.header, ns)
        assert (extras.seq, extras.stamp_s) == (msg.seq, msg.stamp_s)
    elif isinstance(msg, m.StylusImpedanceCommand):
        _stamp(main.header, ns)
        assert [c for pt in main.path for c in (pt.x, pt.y, pt.z)] == list(msg.path_m)
        assert (main.seq, main.stamp_s, main.stiffness, main.damping, main.force_limit, main.valid_until_s) == (
            msg.seq, msg.stamp_s, msg.stiffness, msg.damping, msg.force_limit, msg.valid_until_s)
    elif isinstance(msg, m.Health):
        assert dict(zip(main.rejected_keys, [int(n) for n in main.rejected_counts])) == msg.rejected
        for name in ("seq", "stamp_s", "service", "state", "rate_hz", "cycles", "late_cycles", "max_late_s",
                     "p99_late_s", "detail"):
            assert getattr(main, name) == getattr(msg, name), name
    else:  # ImpedanceCommand, Similarity, Setpoints and ros2_types.MIRRORED: the same fields by name
        _stamp(main.header, ns)
        for name, value in msg.__dict__.items():
            got = getattr(main, name)
            assert (list(got) if isinstance(value, tuple) else got) == (list(value) if isinstance(value, tuple)
                                                                        else value), name


def rosbags_store_from_file(path: Path):
    """An empty rosbags typestore given only the definitions the exported file carries."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    with path.open("rb") as f:
        for schema in make_reader(f).get_summary().schemas.values():
            types = {}
            name, text = schema.name, schema.data.decode()
            for part in text.split("=" * 80 + "\n"):
                if part.startswith("MSG: "):
                    head, _, body = part.partition("\n")
                    name = head[5:].strip()
                    name = name if "/msg/" in name else name.replace("/", "/msg/")
                    text_ = body
                else:
                    text_ = part
                types.update(get_types_from_msg(text_, name))
                name = None
            store.register(types)
    return store
