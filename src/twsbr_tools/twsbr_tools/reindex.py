"""``twsbr-record --reindex BAG``: complete a bag whose recorder was killed (``ros2 bag reindex``).

A recorder killed with SIGKILL leaves its storage file without an end: an MCAP file without
summary and footer (readers that seek to the footer fail: "File end magic is invalid"), a
sqlite3 database without its ``metadata`` row, and no ``metadata.yaml``. Everything the
recorder had flushed (:data:`twsbr_tools.bagwriter.FLUSH_PERIOD_S`) is in the file:

* MCAP: the file is read from the start with mcap's streaming reader, record by record,
  until it ends or a record is cut off (the chunk that was being written when the process
  died); every complete record is written again into a new file with a summary, chunk index
  and footer, which replaces the old one. Schemas and channels come from the file itself
  (type, ``topic_type_hash``, ``offered_qos_profiles``).
* sqlite3: opening the database replays its write-ahead log (committed transactions only);
  the counts and times come from the ``messages`` table, the topics from ``topics``.

Then ``metadata.yaml`` is written (:func:`twsbr_tools.bagwriter.bag_metadata`). A bag that
was closed cleanly comes out with the same messages and metadata.
"""

from __future__ import annotations

import dataclasses
import os
import sqlite3
from pathlib import Path
from typing import Any

import yaml

from . import bagwriter
from .bagwriter import TopicMetadata


class ReindexError(Exception):
    """The bag cannot be reindexed; ``str()`` is one line."""


@dataclasses.dataclass
class ReindexResult:
    """What :func:`reindex` found and wrote."""

    path: Path
    storage: str
    topics: list[TopicMetadata]
    #: The storage file ended inside a record (cut off by a kill); that record is dropped.
    truncated: bool
    #: Whether the file had been closed (summary / metadata row present).
    was_closed: bool

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics)


def storage_file(bag: Path) -> tuple[str, Path]:
    """``(storage, file)`` of the bag directory ``bag`` (its one ``.mcap`` or ``.db3``).

    Raises:
        ReindexError: not a directory, or not exactly one storage file in it.
    """
    if not bag.is_dir():
        raise ReindexError(f'{bag}: not a bag directory')
    files = sorted(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3') and p.is_file())
    if len(files) != 1:
        found = ', '.join(p.name for p in files) or 'none'
        raise ReindexError(f'{bag}: expected one .mcap or .db3 file, found {found}')
    return ('mcap' if files[0].suffix == '.mcap' else 'sqlite3'), files[0]


def _old_metadata(text: str) -> dict[str, Any]:
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return {}
    return value if isinstance(value, dict) else {}


def _type_hash(type_name: str) -> str:
    """The installed type's RIHS01 hash (a bag from a writer that did not store it)."""
    from . import msgtypes

    try:
        return msgtypes.installed_type_hash(type_name) or msgtypes.message_definition(
            type_name)[1]
    except Exception:
        return ''


def _reindex_mcap(bag: Path, file: Path, reindexed_by: str) -> ReindexResult:
    from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    tmp = file.with_name(f'.{file.name}.reindex')
    tmp.unlink(missing_ok=True)
    schemas: dict[int, Any] = {}
    channels: dict[int, tuple[int, TopicMetadata]] = {}  # old channel id -> (new key, topic)
    topics: list[TopicMetadata] = []
    old_meta: dict[str, Any] = {}
    start, end = 2**63 - 1, 0
    truncated = was_closed = False
    seen_any = False
    out = bagwriter.McapStorage(tmp, f'{reindexed_by} (reindexed)')
    try:
        size = file.stat().st_size
        with file.open('rb') as f:
            records = iter(StreamReader(f, validate_crcs=True).records)
            good_end = 0  # file offset after the last complete record
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    break
                except Exception as exc:  # McapError, CRCValidationError, struct.error, ...
                    if not seen_any:
                        raise ReindexError(f'{file}: not an MCAP file ({exc})') from None
                    # No footer: the file ends after a record (killed between two flushes)
                    # or inside one (killed while writing it; everything before is kept).
                    truncated = good_end < size
                    break
                seen_any = True
                good_end = f.tell()
                if isinstance(record, (DataEnd, Footer)):
                    was_closed = True
                    break  # the summary repeats what the data section held
                if isinstance(record, Schema):
                    schemas.setdefault(record.id, record)
                elif isinstance(record, Channel) and record.id not in channels:
                    schema = schemas.get(record.schema_id)
                    type_name = schema.name if schema is not None else ''
                    topic = TopicMetadata(
                        name=record.topic,
                        type=type_name,
                        type_description_hash=(record.metadata.get('topic_type_hash')
                                               or _type_hash(type_name)),
                        offered_qos_profiles=bagwriter.qos_from_yaml(
                            record.metadata.get('offered_qos_profiles', '')),
                        serialization_format=record.message_encoding,
                        message_definition=schema.data.decode('utf-8') if schema else '',
                        definition_encoding=schema.encoding if schema else 'ros2msg',
                    )
                    channels[record.id] = (out.add_topic(topic), topic)
                    topics.append(topic)
                elif isinstance(record, Message) and record.channel_id in channels:
                    key, topic = channels[record.channel_id]
                    out.write(key, record.log_time, record.data, record.publish_time,
                              record.sequence)
                    topic.message_count += 1
                    start, end = min(start, record.log_time), max(end, record.log_time)
                elif isinstance(record, Metadata) and record.name == 'rosbag2':
                    old_meta = _old_metadata(record.metadata.get('serialized_metadata', ''))
        info = _metadata(bag, 'mcap', file.name, topics, start, end, old_meta, reindexed_by)
        out.close(yaml.safe_dump(info, default_flow_style=False, sort_keys=False).rstrip('\n'))
    except BaseException:
        out.abort()
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, file)
    bagwriter.write_metadata_file(bag, info)
    return ReindexResult(bag, 'mcap', topics, truncated, was_closed)


def _reindex_sqlite3(bag: Path, file: Path, reindexed_by: str) -> ReindexResult:
    try:
        conn = sqlite3.connect(str(file), isolation_level=None)
        # The writer leaves WAL mode when it closes the bag (bagwriter.finish_sqlite).
        (journal,) = conn.execute('PRAGMA journal_mode').fetchone()
        rows = conn.execute(
            'SELECT id, name, type, serialization_format, offered_qos_profiles, '
            'type_description_hash FROM topics ORDER BY id').fetchall()
        counts = {tid: (n, lo, hi) for tid, n, lo, hi in conn.execute(
            'SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages '
            'GROUP BY topic_id')}
        old = conn.execute('SELECT metadata FROM metadata ORDER BY id DESC LIMIT 1').fetchone()
        distro = conn.execute('SELECT ros_distro FROM schema LIMIT 1').fetchone()
    except sqlite3.Error as exc:
        raise ReindexError(f'{file}: not a readable rosbag2 sqlite3 database ({exc})') from None
    topics = []
    start, end = 2**63 - 1, 0
    for tid, name, type_name, fmt, qos_text, type_hash in rows:
        n, lo, hi = counts.get(tid, (0, None, None))
        topics.append(TopicMetadata(
            name=name, type=type_name, type_description_hash=type_hash or _type_hash(type_name),
            offered_qos_profiles=bagwriter.qos_from_yaml(qos_text), serialization_format=fmt,
            message_count=n,
        ))
        if n:
            start, end = min(start, lo), max(end, hi)
    old_meta = _old_metadata(old[0]) if old else {}
    if distro and distro[0] and 'ros_distro' not in old_meta:
        old_meta['ros_distro'] = distro[0]
    info = _metadata(bag, 'sqlite3', file.name, topics, start, end, old_meta, reindexed_by)
    conn.execute('INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)',
                 (bagwriter.METADATA_VERSION,
                  yaml.safe_dump(info, default_flow_style=False, sort_keys=False).rstrip('\n')))
    bagwriter.finish_sqlite(conn)
    bagwriter.write_metadata_file(bag, info)
    return ReindexResult(bag, 'sqlite3', topics, False, journal != 'wal')


def _metadata(bag: Path, storage: str, name: str, topics: list[TopicMetadata], start: int,
              end: int, old: dict[str, Any], reindexed_by: str) -> dict[str, Any]:
    custom = dict(old.get('custom_data') or {})
    custom['reindexed_by'] = reindexed_by
    return bagwriter.bag_metadata(
        storage=storage, relative_file=name, topics=topics, start_ns=start, end_ns=end,
        distro=str(old.get('ros_distro') or bagwriter.ros_distro()), custom_data=custom,
    )


def reindex(bag: str | Path, reindexed_by: str = 'twsbr-record --reindex') -> ReindexResult:
    """Rebuild the storage file's index (MCAP) and ``metadata.yaml`` of the bag ``bag``.

    Raises:
        ReindexError: not a bag directory with one storage file, or the file is unreadable.
    """
    bag = Path(bag)
    storage, file = storage_file(bag)
    if storage == 'mcap':
        try:
            return _reindex_mcap(bag, file, reindexed_by)
        except OSError as exc:
            raise ReindexError(f'{file}: {exc}') from None
    return _reindex_sqlite3(bag, file, reindexed_by)
