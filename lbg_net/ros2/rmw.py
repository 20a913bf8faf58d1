"""rmw_zenoh's wire conventions (ROS 2 Jazzy, rmw_zenoh_cpp ``liveliness_utils.cpp`` and
``attachment_helpers.cpp``), so a plain zenoh session is a ROS 2 node to ``ros2 topic
list/echo`` on a machine with rmw_zenoh.

* data key: ``<domain>/<topic without outer slashes>/<dds type>/<type hash>``, e.g.
  ``0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45...``;
* graph tokens (liveliness): ``@ros2_lv/<domain>/<zid>/<nid>/<eid>/<kind>/<enclave>/
  <namespace>/<node>[/<topic>/<dds type>/<type hash>/<qos>]`` with kind NN (node), MP
  (publisher) or MS (subscription), each name mangled (``/`` -> ``%``, empty -> ``%``);
* attachment of every sample: int64 sequence number, int64 source timestamp (ns) and
  the 16-byte source GID, in zenoh's ext serialisation (little-endian integers, the GID
  as a sequence: a LEB128 length then the bytes);
* QoS in a token: ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:
  <lifespan s>,<ns>:<liveliness>,<lease s>,<ns>``, each field empty where it equals the
  default profile (reliable, volatile, keep last 10).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Literal

ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
#: rmw_qos_profile_default, whose fields a QoS string leaves empty
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST = 1


def dds_type_name(typename: str) -> str:
    """``geometry_msgs/msg/Twist`` -> ``geometry_msgs::msg::dds_::Twist_``."""
    pkg, kind, name = _split_type(typename)
    return f"{pkg}::{kind}::dds_::{name}_"


def ros_type_name(dds_name: str) -> str:
    """Inverse of :func:`dds_type_name`; ValueError for anything else."""
    parts = dds_name.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise ValueError(f"not a DDS type name: {dds_name!r}")
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def _split_type(typename: str) -> tuple[str, str, str]:
    parts = typename.split("/")
    if len(parts) != 3 or not all(parts) or parts[1] not in ("msg", "srv", "action"):
        raise ValueError(f"not a ROS 2 type name (pkg/msg/Name): {typename!r}")
    return parts[0], parts[1], parts[2]


def mangle(name: str) -> str:
    return name.replace("/", "%") if name else "%"


def topic_key(domain_id: int, topic: str, typename: str, type_hash: str) -> str:
    return f"{domain_id}/{topic.strip('/')}/{dds_type_name(typename)}/{type_hash}"


@dataclass(frozen=True)
class QoS:
    reliability: Literal[1, 2] = RELIABLE
    durability: Literal[1, 2] = VOLATILE
    depth: int = 10

    def key(self) -> str:
        rel = "" if self.reliability == RELIABLE else str(self.reliability)
        dur = "" if self.durability == VOLATILE else str(self.durability)
        depth = "" if self.depth == 10 else str(self.depth)
        return f"{rel}:{dur}:,{depth}:,:,:,,"


#: sensor_msgs' sensor-data profile (best effort, depth 5), as odometry and scans use
SENSOR_DATA = QoS(BEST_EFFORT, VOLATILE, 5)
DEFAULT = QoS()


@dataclass(frozen=True)
class NodeName:
    name: str
    namespace: str = "/"
    enclave: str = ""
    domain_id: int = 0


def node_token(node: NodeName, zid: str, nid: int) -> str:
    return (f"{ADMIN_SPACE}/{node.domain_id}/{zid}/{nid}/{nid}/NN/{mangle(node.enclave)}/"
            f"{mangle(node.namespace)}/{mangle(node.name)}")


def endpoint_token(node: NodeName, zid: str, nid: int, eid: int, kind: Literal["MP", "MS"], topic: str,
                   typename: str, type_hash: str, qos: QoS) -> str:
    fq = topic if topic.startswith("/") else f"/{topic}"
    return (f"{ADMIN_SPACE}/{node.domain_id}/{zid}/{nid}/{eid}/{kind}/{mangle(node.enclave)}/"
            f"{mangle(node.namespace)}/{mangle(node.name)}/{mangle(fq)}/{dds_type_name(typename)}/"
            f"{type_hash}/{qos.key()}")


def attachment(sequence: int, timestamp_ns: int, gid: bytes) -> bytes:
    if len(gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes (got {len(gid)})")
    return struct.pack("<qqB", sequence, timestamp_ns, GID_SIZE) + gid


def parse_attachment(raw: bytes) -> tuple[int, int, bytes]:
    """(sequence, source timestamp ns, GID); ValueError if it is not an rmw_zenoh attachment."""
    if len(raw) != 17 + GID_SIZE or raw[16] != GID_SIZE:
        raise ValueError(f"not an rmw_zenoh attachment ({len(raw)} bytes)")
    seq, stamp = struct.unpack_from("<qq", raw)
    return seq, stamp, bytes(raw[17:])
