"""rmw_zenoh's wire format as its sources and docs state it (rmw_zenoh_cpp jazzy:
liveliness_utils.cpp, attachment_helpers.cpp, docs/design.md), and CDR bytes equal to an
independent serialiser (mcap-ros2-support's)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import zenoh
from mcap_ros2._dynamic import serialize_dynamic

from lbg_net.errors import ConfigError
from lbg_net.ros2 import rmw
from lbg_net.ros2.node import check_type, typestore

TWIST_HASH = "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"


def test_data_key_and_type_names():
    assert rmw.dds_type_name("geometry_msgs/msg/Twist") == "geometry_msgs::msg::dds_::Twist_"
    assert rmw.ros_type_name("nav_msgs::msg::dds_::Odometry_") == "nav_msgs/msg/Odometry"
    assert typestore().hash_rihs01("geometry_msgs/msg/Twist") == TWIST_HASH  # Jazzy's published hash
    assert rmw.topic_key(0, "/cmd_vel", "geometry_msgs/msg/Twist", TWIST_HASH) == \
        f"0/cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}"
    assert rmw.topic_key(3, "/robot1/odom/", "nav_msgs/msg/Odometry", "H") == \
        "3/robot1/odom/nav_msgs::msg::dds_::Odometry_/H"
    with pytest.raises(ValueError):
        rmw.dds_type_name("Twist")


def test_graph_tokens():
    node = rmw.NodeName("lbg_robot_proxy")
    assert rmw.node_token(node, "a1b2", 0) == "@ros2_lv/0/a1b2/0/0/NN/%/%/lbg_robot_proxy"
    tok = rmw.endpoint_token(rmw.NodeName("n", "/ns/sub", domain_id=7), "z", 0, 11, "MP", "/cmd_vel",
                             "geometry_msgs/msg/Twist", TWIST_HASH, rmw.DEFAULT)
    assert tok == (f"@ros2_lv/7/z/0/11/MP/%/%ns%sub/n/%cmd_vel/geometry_msgs::msg::dds_::Twist_/{TWIST_HASH}/"
                   "::,:,:,:,,")
    assert rmw.SENSOR_DATA.key() == "2::,5:,:,:,,"  # best effort, depth 5; the rest default


def test_attachment_is_zenohs_ext_serialisation():
    gid = bytes(range(16))
    ours = rmw.attachment(42, 1_700_000_000_123_456_789, gid)
    theirs = zenoh.ext.z_serialize((zenoh.ext.Int64(42), zenoh.ext.Int64(1_700_000_000_123_456_789),
                                    [zenoh.ext.UInt8(b) for b in gid])).to_bytes()
    assert ours == theirs and len(ours) == 33
    assert rmw.parse_attachment(ours) == (42, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ValueError):
        rmw.parse_attachment(ours[:-1])


@pytest.mark.parametrize("typename", ["geometry_msgs/msg/Twist", "nav_msgs/msg/Odometry",
                                      "sensor_msgs/msg/LaserScan", "sensor_msgs/msg/Range"])
def test_cdr_bytes_equal_an_independent_serialiser(typename):
    ts = typestore()
    text, _ = ts.generate_msgdef(typename, ros_version=2)
    encode = serialize_dynamic(typename, text)[typename]
    rng = np.random.default_rng(1)
    t = ts.types
    sample = {
        "geometry_msgs/msg/Twist": lambda: t[typename](linear=t["geometry_msgs/msg/Vector3"](x=0.4, y=0.0, z=0.0),
                                                       angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-0.7)),
    }
    if typename == "geometry_msgs/msg/Twist":
        msg = sample[typename]()
        as_dict = {"linear": {"x": 0.4, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": -0.7}}
    elif typename == "sensor_msgs/msg/Range":
        hdr = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=5, nanosec=7), frame_id="sonar")
        msg = t[typename](header=hdr, radiation_type=0, field_of_view=1.0, min_range=0.02, max_range=3.0, range=1.25, variance=0.0)
        as_dict = {"header": {"stamp": {"sec": 5, "nanosec": 7}, "frame_id": "sonar"}, "radiation_type": 0,
                   "field_of_view": 1.0, "min_range": 0.02, "max_range": 3.0, "range": 1.25, "variance": 0.0}
    elif typename == "sensor_msgs/msg/LaserScan":
        r = rng.uniform(0.1, 3.0, 15).astype(np.float32)
        hdr = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="base_link")
        msg = t[typename](header=hdr, angle_min=-0.5, angle_max=0.5, angle_increment=1 / 14, time_increment=0.0,
                          scan_time=0.02, range_min=0.02, range_max=3.0, ranges=r, intensities=np.zeros(0, np.float32))
        as_dict = {"header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "base_link"}, "angle_min": -0.5,
                   "angle_max": 0.5, "angle_increment": 1 / 14, "time_increment": 0.0, "scan_time": 0.02,
                   "range_min": 0.02, "range_max": 3.0, "ranges": [float(x) for x in r], "intensities": []}
    else:
        yaw = 0.3
        hdr = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=9, nanosec=1), frame_id="odom")
        cov = np.arange(36, dtype=float)
        v3 = t["geometry_msgs/msg/Vector3"]
        msg = t[typename](header=hdr, child_frame_id="base_link", pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0),
                                             orientation=t["geometry_msgs/msg/Quaternion"](
                                                 x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
            covariance=cov), twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=v3(x=0.5, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.1)),
            covariance=cov))
        as_dict = {"header": {"stamp": {"sec": 9, "nanosec": 1}, "frame_id": "odom"}, "child_frame_id": "base_link",
                   "pose": {"pose": {"position": {"x": 1.0, "y": 2.0, "z": 0.0},
                                     "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}},
                            "covariance": list(cov)},
                   "twist": {"twist": {"linear": {"x": 0.5, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.1}},
                             "covariance": list(cov)}}
    assert bytes(ts.serialize_cdr(msg, typename)) == encode(as_dict)


def test_unknown_type_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown ROS 2 message type 'lbg_msgs/msg/Nope'"):
        check_type("lbg_msgs/msg/Nope")
