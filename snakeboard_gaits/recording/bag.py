"""rosbag2 bags that Jazzy's ``ros2 bag`` reads: MCAP storage, metadata version 8, raw CDR payloads.

Writing goes through ``rosbags``. Its MCAP writer only closes a chunk once 1 MiB is pending, so a crash
would lose the last megabyte; :class:`BagWriter` closes and flushes the pending chunk every
``flush_period`` seconds instead. A bag cut short by a crash has no MCAP summary or ``metadata.yaml``;
:func:`recover_bag` copies every complete chunk of it into a new, valid bag.
"""
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# Jazzy's rosbag2 writes (and parses QoS as) version 8; rosbags' default 9 is Kilted's.
METADATA_VERSION = 8
EXPERIMENT_FILE = 'experiment.yaml'


def _typestore_for(msgtype, msgdef=None, typestore=None):
    """Return a typestore that knows ``msgtype``, registering it from ``msgdef`` when needed."""
    typestore = typestore or get_typestore(Stores.ROS2_JAZZY)
    if msgtype not in typestore.types:
        if not msgdef:
            raise ValueError(f'unknown message type {msgtype!r} and no definition to register it from')
        typestore.register(get_types_from_msg(msgdef, msgtype))
    return typestore


class BagClosedError(ValueError):
    """Raised when writing to a bag that was closed."""


class BagWriter:
    """A thread-safe rosbag2 writer for raw CDR messages.

    Parameters
    ----------
    path : str or Path
        Bag directory to create; it must not exist yet (nothing is ever overwritten).
    flush_period : float
        Seconds between forced chunk flushes: at most this much recording is lost on a crash.

    Notes
    -----
    Topics are added with :meth:`add_topic` before their first message, e.g. when a publisher is
    discovered, so that the publisher's QoS can be stored as rosbag2 does.
    """

    def __init__(self, path, flush_period=0.5):
        if not flush_period > 0:
            raise ValueError(f'flush_period must be positive, got {flush_period!r}')
        self.path = Path(path)
        self.flush_period = float(flush_period)
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._lock = threading.Lock()
        self._connections = {}
        self.counts = {}
        self._writer = Writer(self.path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._last_flush = time.monotonic()

    @property
    def is_open(self):
        """bool: whether messages can still be written."""
        return self._writer is not None

    def add_topic(self, topic, msgtype, offered_qos=()):
        """Register ``topic`` of ROS 2 type ``msgtype`` (e.g. ``'sensor_msgs/msg/JointState'``).

        Parameters
        ----------
        topic : str
            Fully qualified topic name.
        msgtype : str
            ROS 2 message type; its definition and RIHS01 hash come from the Jazzy type store.
        offered_qos : sequence of rosbags.interfaces.Qos
            The publishers' QoS profiles, stored as ``offered_qos_profiles``.
        """
        with self._lock:
            self._require_open()
            if topic in self._connections:
                raise ValueError(f'topic {topic!r} is already in the bag')
            store = _typestore_for(msgtype, typestore=self._typestore)
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=store, offered_qos_profiles=list(offered_qos))
            self.counts[topic] = 0

    def write(self, topic, timestamp_ns, data):
        """Append one serialized message received at ``timestamp_ns`` (ns since the epoch)."""
        with self._lock:
            self._require_open()
            if topic not in self._connections:
                raise ValueError(f'topic {topic!r} was not added to the bag')
            self._writer.write(self._connections[topic], int(timestamp_ns), bytes(data))
            self.counts[topic] += 1
            if time.monotonic() - self._last_flush >= self.flush_period:
                self._flush_locked()

    def flush(self):
        """Put every message written so far on disk as a complete MCAP chunk (no-op once closed)."""
        with self._lock:
            if self._writer is not None:
                self._flush_locked()

    def close(self):
        """Write the MCAP summary and ``metadata.yaml``; calling it again does nothing."""
        with self._lock:
            if self._writer is not None:
                writer, self._writer = self._writer, None
                writer.close()

    def _flush_locked(self):
        # rosbags has no public chunk flush; these are the McapWriter internals of rosbags 0.11.
        storage = self._writer.storage
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()
        self._last_flush = time.monotonic()

    def _require_open(self):
        if self._writer is None:
            raise BagClosedError(f'bag {self.path} is closed')

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


@dataclass
class BagMessage:
    """One deserialized message: bag timestamp [ns] and the message (rosbags dataclass)."""

    timestamp: int
    msg: object


def read_bag(path, topics=None):
    """Read and deserialize the messages of a rosbag2 bag (ours or ``ros2 bag record``'s).

    Parameters
    ----------
    path : str or Path
        Bag directory (with ``metadata.yaml``) or a single ``.mcap`` file.
    topics : iterable of str, optional
        Only these topics; all by default.

    Returns
    -------
    dict of str to list of BagMessage
        Per topic, the messages in bag-timestamp order.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f'no bag at {path}')
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        raise ValueError(f'{path} has no metadata.yaml: an interrupted recording? '
                         'Run `record_experiment --recover BAG` first.')
    wanted = None if topics is None else set(topics)
    out = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        for conn in connections:
            out.setdefault(conn.topic, [])
        for conn, timestamp, raw in reader.messages(connections=connections):
            out[conn.topic].append(BagMessage(timestamp, reader.deserialize(raw, conn.msgtype)))
    return out


def _complete_records(mcap_file):
    """Yield the records of an MCAP file up to where a crash cut it (a partial record is dropped)."""
    with open(mcap_file, 'rb') as stream:
        try:
            yield from StreamReader(stream).records
        except (McapError, struct.error, EOFError):
            return


def recover_bag(path, output=None):
    """Copy every complete message of an interrupted recording into a new, valid bag.

    Parameters
    ----------
    path : str or Path
        Bag directory whose ``.mcap`` file may lack its summary (process killed while recording).
    output : str or Path, optional
        New bag directory; ``<path>_recovered`` by default. The original is left untouched.

    Returns
    -------
    tuple of (Path, int)
        The recovered bag and the number of messages in it.
    """
    path = Path(path)
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'no .mcap file in {path}')
    output = Path(output) if output is not None else path.with_name(path.name + '_recovered')
    schemas, channels, count = {}, {}, 0
    with BagWriter(output) as writer:
        for mcap_file in files:
            for record in _complete_records(mcap_file):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel) and record.topic not in channels.values():
                    schema = schemas[record.schema_id]
                    _typestore_for(schema.name, schema.data.decode(), writer._typestore)
                    writer.add_topic(record.topic, schema.name)
                    channels[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in channels:
                    writer.write(channels[record.channel_id], record.log_time, record.data)
                    count += 1
    experiment = path / EXPERIMENT_FILE
    if experiment.exists():
        (output / EXPERIMENT_FILE).write_text(experiment.read_text())
    return output, count


def write_experiment_metadata(bag_path, metadata):
    """Write ``metadata`` (a plain dict: gait, parameters, robot config, versions) beside the bag.

    Parameters
    ----------
    bag_path : str or Path
        Existing bag directory (open the :class:`BagWriter` first); the file is
        ``<bag>/experiment.yaml``, which ``ros2 bag`` ignores.
    metadata : dict
        YAML-serializable experiment description.

    Returns
    -------
    Path
        The written file.
    """
    target = Path(bag_path) / EXPERIMENT_FILE
    target.write_text(yaml.safe_dump(metadata, sort_keys=False))
    return target


def read_experiment_metadata(bag_path):
    """Return the experiment metadata stored beside a bag, or an empty dict if there is none."""
    target = Path(bag_path) / EXPERIMENT_FILE
    if not target.exists():
        return {}
    return yaml.safe_load(target.read_text()) or {}
