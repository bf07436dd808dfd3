"""Recorder node: raw CDR of the experiment topics into a rosbag2 bag (MCAP, metadata version 8).

Like ``ros2 bag record``, it subscribes to a topic once a publisher appears and matches the
publishers' QoS (reliable only when every publisher is, so that nothing reliable is lost and best
effort publishers still connect); the bag timestamp is the time of receipt on the node's clock (sim
time with ``use_sim_time``). Parameters: ``output`` (bag directory, must not exist), ``topics``
(names; types from the experiment list or the ROS graph), ``flush_period`` [s], ``depth``.
"""
import importlib
import re
from datetime import datetime, timezone

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)

from snakeboard_gaits.recording import EXPERIMENT_TOPICS, BagWriter, write_experiment_metadata
from snakeboard_gaits.recording.bag import BagClosedError

_TYPE_NAME = re.compile(r'^([A-Za-z_]\w*)/msg/([A-Za-z_]\w*)$')


def message_class(msgtype):
    """Import the Python class of a ROS 2 type name such as ``'sensor_msgs/msg/JointState'``."""
    match = _TYPE_NAME.match(msgtype)
    if not match:
        raise ValueError(f'not a ROS 2 message type name: {msgtype!r}')
    return getattr(importlib.import_module(f'{match[1]}.msg'), match[2])


def default_bag_path():
    """Return ``experiments/<UTC date and time>``, the default bag directory."""
    return 'experiments/' + datetime.now(timezone.utc).strftime('exp_%Y%m%d_%H%M%S')


def _bag_qos(profile):
    """Convert an rclpy QoSProfile into the rosbags form stored as ``offered_qos_profiles``."""
    def seconds(duration):
        sec, nsec = divmod(duration.nanoseconds, 10**9)
        return QosTime(sec=int(sec), nsec=int(nsec))
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=seconds(profile.deadline), lifespan=seconds(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=seconds(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class Recorder(Node):
    """Writes every message of the configured topics into one bag.

    Parameters
    ----------
    metadata : dict, optional
        Experiment description written to ``<bag>/experiment.yaml`` at start.
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``).
    """

    def __init__(self, metadata=None, **kwargs):
        super().__init__('recorder', **kwargs)
        self.declare_parameter('output', '')
        self.declare_parameter('topics', [name for name, _ in EXPERIMENT_TOPICS])
        self.declare_parameter('flush_period', 0.5)
        self.declare_parameter('depth', 1000)
        self.declare_parameter('discovery_period', 0.1)
        output = self.get_parameter('output').value or default_bag_path()
        self._depth = self.get_parameter('depth').value
        if self._depth < 1:
            raise ValueError(f'depth must be >= 1, got {self._depth}')
        known_types = dict(EXPERIMENT_TOPICS)
        self._pending = {self.resolve_topic_name(name): known_types.get(self.resolve_topic_name(name))
                         for name in self.get_parameter('topics').value}
        self.bag = BagWriter(output, flush_period=self.get_parameter('flush_period').value)
        if metadata is not None:
            write_experiment_metadata(self.bag.path, metadata)
        self._subscriptions_by_topic = {}
        # Also flush when messages stop coming, so a crash after the last message loses nothing.
        self._flusher = self.create_timer(self.bag.flush_period, self.bag.flush)
        self._discovery = self.create_timer(self.get_parameter('discovery_period').value,
                                            self._subscribe_discovered)
        self._subscribe_discovered()
        self.get_logger().info(f'recording {len(self._pending)} topics into {self.bag.path}')

    @property
    def pending_topics(self):
        """list of str: topics without a publisher yet (not subscribed)."""
        return sorted(self._pending)

    @property
    def message_counts(self):
        """dict of str to int: messages written per subscribed topic."""
        return dict(self.bag.counts)

    def _subscribe_discovered(self):
        graph_types = None
        for topic, msgtype in list(self._pending.items()):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            if msgtype is None:
                graph_types = graph_types or dict(self.get_topic_names_and_types())
                msgtype = graph_types.get(topic, [None])[0]
                if msgtype is None:
                    continue
            self._subscribe(topic, msgtype, [p.qos_profile for p in publishers])
            del self._pending[topic]
        if not self._pending:
            self._discovery.cancel()

    def _subscribe(self, topic, msgtype, offered):
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        qos = QoSProfile(
            depth=self._depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        self.bag.add_topic(topic, msgtype, offered_qos=[_bag_qos(q) for q in offered])
        self._subscriptions_by_topic[topic] = self.create_subscription(
            message_class(msgtype), topic, lambda data, t=topic: self._write(t, data), qos, raw=True)
        self.get_logger().debug(f'subscribed to {topic} ({msgtype}, reliable={reliable})')

    def _write(self, topic, data):
        try:
            self.bag.write(topic, self.get_clock().now().nanoseconds, data)
        except BagClosedError:
            pass  # a message still in flight while close() ran: the recording has ended


    def close(self):
        """Stop recording and close the bag cleanly (summary and metadata.yaml)."""
        for subscription in self._subscriptions_by_topic.values():
            self.destroy_subscription(subscription)
        self._subscriptions_by_topic.clear()
        self._flusher.cancel()
        self.bag.close()


def record_until_shutdown(node):
    """Spin ``node`` until SIGINT/SIGTERM, then close its bag and shut rclpy down.

    Returns
    -------
    dict of str to int
        Messages written per topic.
    """
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return node.message_counts


def main(args=None):
    """Run the recorder until SIGINT/SIGTERM, then close the bag."""
    rclpy.init(args=args)
    record_until_shutdown(Recorder())
