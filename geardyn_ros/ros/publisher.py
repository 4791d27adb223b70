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
    would lose messages once ``qos.depth`` blocks were waiting for it (a pass of blocks fills a
    depth of 10 at once). So before a block that would overrun the depth, the sink waits until
    every reliable subscriber has acknowledged what it was sent (at most ``ACK_TIMEOUT_S``, so
    that a stalled subscriber does not hold the run forever): the run goes at its slowest
    reliable subscriber's pace, and loses nothing."""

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
        self._ack_every = qos.depth if encoder.settings.clock and reliable else 0  # [blocks]
        self._unacked = 0  # blocks published since the subscribers last acknowledged all

    def subscriptions(self) -> int:
        """Subscriptions matched on the block topics and /clock (not /diagnostics)."""
        return sum(p.get_subscription_count() for rel, p in self.pubs.items() if rel != DIAGNOSTICS_TOPIC[0])

    def open(self, run: RunContext) -> None:
        pass

    def stage(self, blocks: list[RunBlock]) -> None:
        self.encoder.encode(blocks)

    def write(self, rb: RunBlock) -> None:
        if self._ack_every and self._unacked >= self._ack_every:
            self._wait_acknowledged()
        for rel, data in self.encoder.messages(rb):
            self.pubs[rel].publish(data)
        self._unacked += 1

    def _wait_acknowledged(self) -> None:
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for pub in self.pubs.values():
            pub.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
        self._unacked = 0

    def status(self, st: RunStatus) -> None:
        self.pubs[DIAGNOSTICS_TOPIC[0]].publish(self.encoder.status(st))

    def close(self) -> None:
        if self._ack_every and self._unacked:  # the last blocks reach the subscribers before the node goes
            self._wait_acknowledged()
