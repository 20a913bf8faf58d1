"""A minimal ROS 2 node on a zenoh session, speaking rmw_zenoh: publishers and
subscriptions of ROS 2 message types with CDR from rosbags' typestore, announced in
the ROS 2 graph by liveliness tokens. Malformed or foreign samples are counted and
dropped, never raised into the caller."""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh
from rosbags.typesys import Stores, get_typestore

from lbg_net.bus.transport import RejectCounter
from lbg_net.errors import ConfigError
from lbg_net.ros2 import rmw

_TYPESTORE = None
_LOCK = threading.Lock()


def typestore():
    """The ROS 2 Jazzy message definitions (common_interfaces), loaded once."""
    global _TYPESTORE
    with _LOCK:
        if _TYPESTORE is None:
            _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
        return _TYPESTORE


def check_type(typename: str) -> None:
    if typename not in typestore().types:
        raise ConfigError(f"unknown ROS 2 message type {typename!r} (not in the Jazzy typestore)")


class Ros2Node:
    """One ROS 2 node; ``close`` undeclares everything it declared."""

    def __init__(self, session: zenoh.Session, name: rmw.NodeName, rejects: RejectCounter | None = None):
        self.session = session
        self.name = name
        self.zid = str(session.info.zid())
        self.nid = 0
        self._next_eid = 1
        self.rejects = rejects or RejectCounter()
        self._declared: list[Any] = [session.liveliness().declare_token(rmw.node_token(name, self.zid, self.nid))]

    def _gid(self, eid: int) -> bytes:
        return hashlib.blake2b(f"{self.zid}/{self.nid}/{eid}".encode(), digest_size=rmw.GID_SIZE).digest()

    def _endpoint(self, kind, topic: str, typename: str, qos: rmw.QoS) -> tuple[str, int]:
        check_type(typename)
        type_hash = typestore().hash_rihs01(typename)
        eid, self._next_eid = self._next_eid, self._next_eid + 1
        token = rmw.endpoint_token(self.name, self.zid, self.nid, eid, kind, topic, typename, type_hash, qos)
        self._declared.append(self.session.liveliness().declare_token(token))
        return rmw.topic_key(self.name.domain_id, topic, typename, type_hash), eid

    def publisher(self, topic: str, typename: str, qos: rmw.QoS = rmw.DEFAULT) -> Ros2Publisher:
        key, eid = self._endpoint("MP", topic, typename, qos)
        pub = self.session.declare_publisher(
            key, reliability=zenoh.Reliability.RELIABLE if qos.reliability == rmw.RELIABLE
            else zenoh.Reliability.BEST_EFFORT, congestion_control=zenoh.CongestionControl.DROP)
        self._declared.append(pub)
        return Ros2Publisher(pub, typename, self._gid(eid))

    def subscription(self, topic: str, typename: str, callback: Callable[[Any], None],
                     qos: rmw.QoS = rmw.DEFAULT) -> None:
        """``callback(msg)`` for each sample that decodes as ``typename`` (on a zenoh thread)."""
        key, _ = self._endpoint("MS", topic, typename, qos)
        store = typestore()

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = store.deserialize_cdr(sample.payload.to_bytes(), typename)
            except Exception:  # noqa: BLE001 - any decode failure of foreign bytes is a reject
                self.rejects.add(topic, "cdr", "sample did not decode as " + typename)
                return
            callback(msg)

        # any type hash: a robot built against another distro's definitions still talks
        self._declared.append(self.session.declare_subscriber(key.rsplit("/", 1)[0] + "/*", on_sample))

    def close(self) -> None:
        for d in reversed(self._declared):
            try:
                d.undeclare()
            except Exception:  # noqa: BLE001 - the session may already be closed
                pass
        self._declared.clear()


class Ros2Publisher:
    def __init__(self, pub, typename: str, gid: bytes):
        self._pub = pub
        self.typename = typename
        self._gid = gid
        self._seq = 0
        self._serialize = typestore().serialize_cdr

    def put(self, msg: Any) -> None:
        self._seq += 1
        self._pub.put(bytes(self._serialize(msg, self.typename)),
                      attachment=rmw.attachment(self._seq, time.time_ns(), self._gid))
