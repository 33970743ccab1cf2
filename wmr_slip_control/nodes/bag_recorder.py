"""``bag_recorder``: records topics to a rosbag2 directory (metadata.yaml + MCAP).

Topic types are discovered from the graph; each topic is subscribed with the durability and
reliability of its publishers (so latched topics arrive even when recorded late) and its
payloads are written as received, with the reception time (simulated time with
``use_sim_time``) as log time. The bag is finished when a message arrives on ``stop_topic``
(after ``drain_time`` for messages still in flight), on SIGINT or SIGTERM, and in every case the
node reports per topic how many messages it received and wrote.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from ..bag.writer import BagWriteError, BagWriter
from ..messages import message_class_of
from ..params.schemas import BAG_RECORDER
from ..params.spec import ParameterError
from .params import declare
from .runtime import WmrNode, main_for

DISCOVERY_PERIOD = 0.1
"""Wall-clock seconds between looks at the graph for topics still to subscribe."""
_INFINITE = QosTime(0x7FFFFFFF, 0xFFFFFFFF)


def _bag_qos(profile: QoSProfile) -> Qos:
    return Qos(QosHistory.KEEP_LAST, profile.depth,
               QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
               else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else QosDurability.VOLATILE,
               _INFINITE, _INFINITE, QosLiveliness.AUTOMATIC, _INFINITE, False)


class BagRecorder(WmrNode):
    def __init__(self, **node_options: Any) -> None:
        super().__init__("bag_recorder", **node_options)
        values = declare(self, BAG_RECORDER)
        try:
            self._bag = BagWriter(Path(values["output"]), compression=values["compression"],
                                  overwrite=values["overwrite"])
        except BagWriteError as exc:
            raise ParameterError(f"bag_recorder: invalid output: {exc}") from None
        self._stop_topic = values["stop_topic"]
        wanted = [*values["topics"], self._stop_topic] if self._stop_topic else values["topics"]
        self._pending = list(dict.fromkeys(wanted))
        self._drain_time = values["drain_time"]
        self._discovery_deadline = time.monotonic() + values["discovery_timeout"]
        self._warned_missing = False
        self._stopping = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._subscriptions_by_topic: dict[str, object] = {}
        self._discovery = self.create_timer(DISCOVERY_PERIOD, self._discover, clock=self._steady)
        self.get_logger().info(f"recording {len(self._pending)} topics to {self._bag.path}")
        self._discover()

    def _discover(self) -> None:
        types = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            if topic not in types:
                continue
            msgtype = types[topic][0]
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._subscribe(topic, msgtype, [info.qos_profile for info in publishers])
            self._pending.remove(topic)
        if self._pending and not self._warned_missing and time.monotonic() > self._discovery_deadline:
            self._warned_missing = True
            self.get_logger().warn(f"no publisher yet for {', '.join(self._pending)}; still waiting")
        if not self._pending:
            self._discovery.cancel()

    def _subscribe(self, topic: str, msgtype: str, offered: list[QoSProfile]) -> None:
        try:
            self._bag.add_topic(topic, msgtype, [_bag_qos(q) for q in offered])
        except BagWriteError as exc:
            self.get_logger().error(f"{exc}; not recorded")
            return
        latched = any(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        qos = QoSProfile(depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        message_class = message_class_of(msgtype)
        self._subscriptions_by_topic[topic] = self.create_subscription(
            message_class, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True)

    def _on_message(self, topic: str, data: bytes) -> None:
        self._bag.write(topic, self.get_clock().now().nanoseconds, data)
        if topic == self._stop_topic and not self._stopping:
            self._stopping = True
            self.get_logger().info(f"{topic} received: finishing the bag in {self._drain_time:g} s")
            self.create_timer(max(self._drain_time, 1e-3), lambda: self.finish(0), clock=self._steady)

    def close(self) -> None:
        self._bag.close()
        for topic, counts in self._bag.counts.items():
            self.get_logger().info(f"{topic}: received {counts.received}, written {counts.written}")
        missing = ", ".join(self._pending)
        if missing:
            self.get_logger().warn(f"never published, not in the bag: {missing}")
        self.get_logger().info(f"bag: {self._bag.path}")


main = main_for(BagRecorder)
