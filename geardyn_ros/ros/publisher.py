"""The ROS publisher sink: every block's messages on the node's topics, /diagnostics for each
status, /clock in simulated time."""

from __future__ import annotations

import time

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ..engine import RunBlock, RunContext, RunStatus
from .outputs import CLOCK_TOPIC, DIAGNOSTICS_TOPIC, RosEncoder, block_topics, message_class

__all__ = ["ACK_TIMEOUT_S", "RosPublisherSink"]

ACK_TIMEOUT_S = 5.0  # [s of wall time] in simulated time, the longest wait for the reliable subscribers


class RosPublisherSink:
    """Publishes the encoder's bytes (serialised once, shared with the bag sink): encoded when the
    block is computed (``stage``), published when it is due (``write``).

    In simulated time the node runs as fast as it can, and a reliable subscriber slower than that
    would lose messages once a topic's history depth of them were waiting for it (a pass of
    blocks fills a depth of 10 at once). So before a message that would overrun its topic's
    depth, the sink waits until every reliable subscriber of that topic has acknowledged what it
    was sent (at most ``ACK_TIMEOUT_S``, so that a stalled subscriber does not hold the run
    forever): the run goes at its slowest reliable subscriber's pace, and loses nothing. The
    acknowledgements answer the writers' heartbeats, which Fast DDS sends every 3 s by default;
    the node's simulated-time profile makes it 10 ms (``node.SIM_TIME_FASTDDS_PROFILE``)."""

    paced = True

    def __init__(self, node: Node, encoder: RosEncoder, qos: QoSProfile) -> None:
        self.encoder = encoder
        self.pubs = {
            rel: node.create_publisher(message_class(t), rel, qos) for rel, t in block_topics().items()
        }
        self.pubs[DIAGNOSTICS_TOPIC[0]] = node.create_publisher(message_class(DIAGNOSTICS_TOPIC[1]),
                                                                DIAGNOSTICS_TOPIC[0], 10)  # fmt: skip
        if encoder.settings.clock:
            self.pubs[CLOCK_TOPIC[0]] = node.create_publisher(
                message_class(CLOCK_TOPIC[1]), CLOCK_TOPIC[0], 10
            )
        reliable = qos.reliability == ReliabilityPolicy.RELIABLE
        self._wait_acks = encoder.settings.clock and reliable
        self._depth = {rel: p.qos_profile.depth for rel, p in self.pubs.items()}
        self._unacked = dict.fromkeys(self.pubs, 0)  # messages since the topic's subscribers acknowledged all

    def subscriptions(self) -> int:
        """Subscriptions matched on the block topics and /clock (not /diagnostics)."""
        return sum(p.get_subscription_count() for rel, p in self.pubs.items() if rel != DIAGNOSTICS_TOPIC[0])

    def open(self, run: RunContext) -> None:
        pass

    def stage(self, blocks: list[RunBlock]) -> None:
        self.encoder.encode(blocks)

    def write(self, rb: RunBlock) -> None:
        if not self._wait_acks:
            for rel, data in self.encoder.messages(rb):
                self.pubs[rel].publish(data)
            return
        for rel, data in self.encoder.messages(rb):
            self._publish(rel, data)

    def _publish(self, rel: str, data) -> None:
        if self._wait_acks:
            if self._unacked[rel] >= self._depth[rel]:
                self.pubs[rel].wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
                self._unacked[rel] = 0
            self._unacked[rel] += 1
        self.pubs[rel].publish(data)

    def status(self, st: RunStatus) -> None:
        self._publish(DIAGNOSTICS_TOPIC[0], self.encoder.status(st))

    def close(self) -> None:
        if not self._wait_acks:
            return
        # the last blocks reach their subscribers before the node goes (not /diagnostics, which
        # would wait for a heartbeat: 3 s under a profile of the user's own)
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for rel, pub in self.pubs.items():
            if rel != DIAGNOSTICS_TOPIC[0] and self._unacked[rel] and pub.get_subscription_count():
                pub.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
