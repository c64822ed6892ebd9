"""rosbag2 bags as ROS 2 Jazzy writes them (MCAP or sqlite3), durable under SIGKILL.

Layout, as Jazzy's rosbag2 storage plugins write it (``rosbag2_storage_mcap``,
``rosbag2_storage_sqlite3``, metadata version 9):

* ``metadata.yaml``: ``rosbag2_bagfile_information`` with the keys in Jazzy's order,
  ``ros_distro`` from ``ROS_DISTRO`` (default ``jazzy``), each topic's type, RIHS01
  ``type_description_hash`` and ``offered_qos_profiles`` (v9: a list of mappings with the
  policies as rmw names them, ``keep_last``, ``reliable``, ...; durations as ``sec``/``nsec``);
* MCAP: profile ``ros2``, uncompressed chunks, schemas ``ros2msg``, channels with the user
  data ``offered_qos_profiles`` (the same list as YAML text) and ``topic_type_hash``; message
  ``log_time`` = receive time, ``publish_time`` = the publisher's source time, ``sequence`` =
  the publisher's sequence number (Jazzy writes 0); a ``rosbag2`` metadata record with
  ``serialized_metadata`` at the end (and one at the start, for a reindex after a kill);
* sqlite3: the schema-version-4 tables (``schema``, ``metadata``, ``topics``,
  ``message_definitions``, ``messages``).

Durability: what reaches the file survives a SIGKILL of the recorder (the kernel keeps the
page cache), so the writer pushes data out at least every :data:`FLUSH_PERIOD_S`: an MCAP
chunk with its message index, written and flushed (:meth:`mcap.writer.Writer.flush`), or a
committed sqlite3 transaction (WAL journal, ``synchronous=NORMAL``: Jazzy's "resilient"
preset). A killed bag has everything but the last flush period and no ``metadata.yaml``;
``twsbr-record --reindex`` (:mod:`twsbr_tools.reindex`) completes it. Power loss is not
covered (no fsync).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import sqlite3
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

#: ``ros_distro`` when ``ROS_DISTRO`` is not set: the distribution twsbr targets.
DEFAULT_ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
STORAGES = ('mcap', 'sqlite3')
EXTENSIONS = {'mcap': '.mcap', 'sqlite3': '.db3'}
#: Longest time [s] received data stays in memory before it is written to the file.
FLUSH_PERIOD_S = 0.5
#: MCAP chunk size limit [bytes] (mcap's C++ default, which Jazzy's plugin keeps).
MCAP_CHUNK_SIZE = 768 * 1024
#: sqlite3 schema version Jazzy writes.
SQLITE_SCHEMA_VERSION = 4

_SQLITE_SCHEMA = """
CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
  metadata TEXT NOT NULL);
CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
  serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
  encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL,
  type_description_hash TEXT NOT NULL);
CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
  timestamp INTEGER NOT NULL, data BLOB NOT NULL);
CREATE INDEX timestamp_idx ON messages (timestamp ASC);
"""


def ros_distro(environ: Mapping[str, str] | None = None) -> str:
    """``ROS_DISTRO`` of the environment, else :data:`DEFAULT_ROS_DISTRO`."""
    env = os.environ if environ is None else environ
    return env.get('ROS_DISTRO', '').strip() or DEFAULT_ROS_DISTRO


@dataclasses.dataclass
class TopicMetadata:
    """One topic of a bag (rosbag2's ``TopicMetadata`` + message definition + count)."""

    name: str
    type: str
    type_description_hash: str
    #: Jazzy v9 QoS mappings (:func:`twsbr_tools.msgtypes.jazzy_qos`).
    offered_qos_profiles: list[dict[str, Any]]
    serialization_format: str = 'cdr'
    message_definition: str = ''
    definition_encoding: str = 'ros2msg'
    message_count: int = 0


def qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The QoS list as YAML text (rosbag2's ``serialize_rclcpp_qos_vector``)."""
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).rstrip('\n')


def qos_from_yaml(text: str) -> list[dict[str, Any]]:
    """Inverse of :func:`qos_yaml` (an empty or unreadable text gives ``[]``)."""
    try:
        value = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return list(value) if isinstance(value, list) else []


def bag_metadata(
    *,
    storage: str,
    relative_file: str,
    topics: Sequence[TopicMetadata],
    start_ns: int,
    end_ns: int,
    distro: str,
    custom_data: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` (metadata version 9), keys in Jazzy's order."""
    count = sum(t.message_count for t in topics)
    start = int(start_ns) if count else 0
    duration = max(0, int(end_ns) - int(start_ns)) if count else 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': storage,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': list(t.offered_qos_profiles),
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': t.message_count,
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [relative_file],
        'files': [{
            'path': relative_file,
            'starting_time': {'nanoseconds_since_epoch': start},
            'duration': {'nanoseconds': duration},
            'message_count': count,
        }],
        'custom_data': dict(custom_data or {}),
        'ros_distro': distro,
    }


def _dump(data: Any) -> str:
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False)


def write_metadata_file(bag_dir: Path, info: Mapping[str, Any]) -> Path:
    """``bag_dir/metadata.yaml`` from :func:`bag_metadata` (written to a temp file, renamed)."""
    path = bag_dir / 'metadata.yaml'
    tmp = path.with_name('.metadata.yaml.tmp')
    tmp.write_text(_dump({'rosbag2_bagfile_information': dict(info)}), encoding='utf-8')
    tmp.replace(path)
    return path


# --------------------------------------------------------------------------------------
# Storages.
class McapStorage:
    """An MCAP file in the rosbag2 ``ros2`` profile; :meth:`flush` ends the current chunk."""

    def __init__(self, file: Path, library: str) -> None:
        from mcap.writer import CompressionType, Writer

        self.file = file
        self._stream = file.open('xb')
        self._writer = Writer(self._stream, chunk_size=MCAP_CHUNK_SIZE,
                              compression=CompressionType.NONE)
        self._writer.start(profile='ros2', library=library)
        self._schemas: dict[str, int] = {}

    def add_topic(self, topic: TopicMetadata) -> int:
        schema_id = self._schemas.get(topic.type)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                topic.type, topic.definition_encoding, topic.message_definition.encode('utf-8')
            )
            self._schemas[topic.type] = schema_id
        return self._writer.register_channel(
            topic.name, topic.serialization_format, schema_id,
            {'offered_qos_profiles': qos_yaml(topic.offered_qos_profiles),
             'topic_type_hash': topic.type_description_hash},
        )

    def write(self, key: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        # MCAP's sequence is 32 bits; DDS numbers are 64.
        self._writer.add_message(key, log_time, bytes(data), publish_time, sequence & 0xFFFFFFFF)

    def flush(self) -> None:
        self._writer.flush()

    def add_metadata(self, metadata_text: str) -> None:
        """A ``rosbag2`` metadata record (``serialized_metadata``: the bag's metadata YAML)."""
        self._writer.flush()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': metadata_text})

    def close(self, metadata_text: str) -> None:
        self.add_metadata(metadata_text)
        self._writer.finish()
        self._stream.close()

    def abort(self) -> None:
        """Close the file as it is (no summary): what was flushed stays readable."""
        self._stream.close()


class Sqlite3Storage:
    """A rosbag2 sqlite3 database; writes go into a transaction that :meth:`flush` commits."""

    def __init__(self, file: Path, distro: str) -> None:
        if file.exists():
            raise FileExistsError(f'{file} exists already')
        self.file = file
        self._conn = sqlite3.connect(str(file), isolation_level=None)  # explicit transactions
        self._conn.execute('PRAGMA journal_mode=WAL')
        self._conn.execute('PRAGMA synchronous=NORMAL')
        self._conn.executescript('BEGIN;' + _SQLITE_SCHEMA + 'COMMIT;')
        self._conn.execute('INSERT INTO schema (schema_version, ros_distro) VALUES (?, ?)',
                           (SQLITE_SCHEMA_VERSION, distro))
        self._definitions: set[str] = set()
        self._in_transaction = False

    def add_topic(self, topic: TopicMetadata) -> int:
        self.flush()
        conn = self._conn
        conn.execute('BEGIN')
        cur = conn.execute(
            'INSERT INTO topics (name, type, serialization_format, offered_qos_profiles, '
            'type_description_hash) VALUES (?, ?, ?, ?, ?)',
            (topic.name, topic.type, topic.serialization_format,
             qos_yaml(topic.offered_qos_profiles), topic.type_description_hash),
        )
        if topic.type not in self._definitions:
            self._definitions.add(topic.type)
            conn.execute(
                'INSERT INTO message_definitions (topic_type, encoding, '
                'encoded_message_definition, type_description_hash) VALUES (?, ?, ?, ?)',
                (topic.type, topic.definition_encoding, topic.message_definition,
                 topic.type_description_hash),
            )
        conn.execute('COMMIT')
        return int(cur.lastrowid)

    def write(self, key: int, log_time: int, data: bytes, publish_time: int, sequence: int) -> None:
        if not self._in_transaction:
            self._conn.execute('BEGIN')
            self._in_transaction = True
        self._conn.execute('INSERT INTO messages (timestamp, topic_id, data) VALUES (?, ?, ?)',
                           (log_time, key, bytes(data)))

    def flush(self) -> None:
        if self._in_transaction:
            self._conn.execute('COMMIT')
            self._in_transaction = False

    def add_metadata(self, metadata_text: str) -> None:
        """A row of the ``metadata`` table (the bag's metadata YAML), committed."""
        self.flush()
        self._conn.execute('INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)',
                           (METADATA_VERSION, metadata_text))

    def close(self, metadata_text: str) -> None:
        self.add_metadata(metadata_text)
        finish_sqlite(self._conn)

    def abort(self) -> None:
        """Commit what was written and close (no metadata)."""
        try:
            self.flush()
        finally:
            self._conn.close()


def finish_sqlite(conn: sqlite3.Connection) -> None:
    """Fold the WAL into the database and close it: the bag is one ``.db3`` file again."""
    conn.execute('PRAGMA wal_checkpoint(TRUNCATE)')
    conn.execute('PRAGMA journal_mode=DELETE')
    conn.close()


# --------------------------------------------------------------------------------------
class BagWriter:
    """A new rosbag2 bag directory: ``open``, ``add_topic``, ``write``..., ``close``.

    Args:
        path: the bag directory to create (must not exist).
        storage: ``mcap`` or ``sqlite3``.
        distro: ``ros_distro`` of the metadata (default: :func:`ros_distro`).
        custom_data: the metadata's ``custom_data``.
        flush_period_s: longest time written data stays buffered (see the module docs).
        library: MCAP header ``library``.
    """

    def __init__(
        self,
        path: Path,
        storage: str = 'mcap',
        *,
        distro: str | None = None,
        custom_data: Mapping[str, str] | None = None,
        flush_period_s: float = FLUSH_PERIOD_S,
        library: str = 'twsbr',
    ) -> None:
        if storage not in STORAGES:
            raise ValueError(f'storage must be one of {STORAGES}, got {storage!r}')
        self.path = Path(path)
        self.storage_id = storage
        self.distro = distro or ros_distro()
        self.custom_data = dict(custom_data or {})
        self.flush_period_s = flush_period_s
        self.library = library
        self.topics: list[TopicMetadata] = []
        self._keys: list[int] = []
        self._storage: McapStorage | Sqlite3Storage | None = None
        self.start_ns = 2**63 - 1
        self.end_ns = 0
        self._last_flush = time.monotonic()

    @property
    def file(self) -> Path:
        """The storage file, ``<dir>/<dir name>.mcap`` (``.db3``) as rosbag2 names it."""
        return self.path / f'{self.path.name}{EXTENSIONS[self.storage_id]}'

    @property
    def is_open(self) -> bool:
        return self._storage is not None

    def open(self) -> None:
        """Create the directory and the storage file.

        Raises:
            FileExistsError: the directory exists.
            OSError: it cannot be created.
        """
        self.path.mkdir(parents=True)
        try:
            if self.storage_id == 'mcap':
                self._storage = McapStorage(self.file, self.library)
            else:
                self._storage = Sqlite3Storage(self.file, self.distro)
            # An early copy of the metadata (no topics yet): what a reindex of a killed bag
            # takes ros_distro and custom_data from. Readers take the last one.
            self._storage.add_metadata(_dump(self.metadata()).rstrip('\n'))
        except BaseException:
            shutil.rmtree(self.path, ignore_errors=True)
            raise
        self._last_flush = time.monotonic()

    def add_topic(self, topic: TopicMetadata) -> int:
        """Register ``topic``; returns the handle :meth:`write` takes."""
        assert self._storage is not None, 'bag not open'
        self._keys.append(self._storage.add_topic(topic))
        self.topics.append(topic)
        return len(self.topics) - 1

    def write(self, handle: int, log_time_ns: int, data: bytes | memoryview,
              publish_time_ns: int = 0, sequence: int = 0) -> None:
        """Write one serialized message (receive time ``log_time_ns``)."""
        assert self._storage is not None, 'bag not open'
        self._storage.write(self._keys[handle], log_time_ns, data,
                            publish_time_ns or log_time_ns, sequence)
        self.topics[handle].message_count += 1
        if log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        if log_time_ns > self.end_ns:
            self.end_ns = log_time_ns

    def flush_if_due(self, now: float | None = None) -> bool:
        """:meth:`flush` when :attr:`flush_period_s` has passed since the last one."""
        now = time.monotonic() if now is None else now
        if now - self._last_flush < self.flush_period_s:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Push everything written so far to the file (a chunk / a commit)."""
        if self._storage is not None:
            self._storage.flush()
        self._last_flush = time.monotonic()

    def metadata(self) -> dict[str, Any]:
        return bag_metadata(
            storage=self.storage_id, relative_file=self.file.name, topics=self.topics,
            start_ns=self.start_ns, end_ns=self.end_ns, distro=self.distro,
            custom_data=self.custom_data,
        )

    def close(self) -> dict[str, Any]:
        """Finish the storage file (summary / metadata row) and write ``metadata.yaml``."""
        assert self._storage is not None, 'bag not open'
        info = self.metadata()
        storage, self._storage = self._storage, None
        storage.close(_dump(info).rstrip('\n'))
        write_metadata_file(self.path, info)
        return info

    def abort(self) -> None:
        """Close the storage file as it is, without metadata (``--reindex`` can complete it)."""
        storage, self._storage = self._storage, None
        if storage is not None:
            storage.abort()

    def discard(self) -> None:
        """Close and delete the whole bag directory (a recording that never started)."""
        try:
            self.abort()
        finally:
            shutil.rmtree(self.path, ignore_errors=True)
