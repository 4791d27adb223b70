"""The ROS publisher sink: every block's messages on the node's topics, /diagnostics for each
status, /clock in simulated time."""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile

from ..engine import RunBlock, RunContext, RunStatus
from .outputs import CLOCK_TOPIC, DIAGNOSTICS_TOPIC, RosEncoder, block_topics, message_class

__all__ = ["RosPublisherSink"]


class RosPublisherSink:
    """Publishes the encoder's bytes (serialised once, shared with the bag sink): encoded when the
    block is computed (``stage``), published when it is due (``write``)."""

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

    def subscriptions(self) -> int:
        """Subscriptions matched on the block topics and /clock (not /diagnostics)."""
        return sum(p.get_subscription_count() for rel, p in self.pubs.items() if rel != DIAGNOSTICS_TOPIC[0])

    def open(self, run: RunContext) -> None:
        pass

    def stage(self, blocks: list[RunBlock]) -> None:
        self.encoder.encode(blocks)

    def write(self, rb: RunBlock) -> None:
        for rel, data in self.encoder.messages(rb):
            self.pubs[rel].publish(data)

    def status(self, st: RunStatus) -> None:
        self.pubs[DIAGNOSTICS_TOPIC[0]].publish(self.encoder.status(st))

    def close(self) -> None:
        pass
