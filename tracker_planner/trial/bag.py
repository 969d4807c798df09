"""
rosbag2 (version 9, MCAP) writing and reading around the rosbags library.

A killed recorder must lose at most about one second of data. The rosbags MCAP
writer keeps up to 1 MiB of messages in memory and writes the summary, the
footer and ``metadata.yaml`` only on close, so a SIGKILL leaves an unreadable
file. :class:`SplitBagWriter` therefore writes the bag as a sequence of small,
complete MCAP files (like ``ros2 bag record --max-bag-duration``): every
``split_period_s`` it closes the current file and rewrites ``metadata.yaml``
atomically to list every closed file. A kill loses only the open file.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import shutil
import tempfile
import time
from typing import Iterator, Optional, Sequence

from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore
import yaml

BAG_VERSION = 9
_Dumper = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)
_TYPESTORE: Optional[Typestore] = None


def jazzy_typestore() -> Typestore:
    """Return the (cached) rosbags type store of ROS 2 Jazzy, pinned on purpose."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def ros_type_name(type_name: str) -> str:
    """Normalise ``pkg/Msg`` or ``pkg/msg/Msg`` to the rosbag2 form ``pkg/msg/Msg``."""
    parts = type_name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return type_name


class BagExistsError(FileExistsError):
    """The bag folder already exists; bags are never overwritten."""


@dataclass
class _Topic:
    name: str
    msgtype: str
    qos: tuple[Qos, ...]
    count: int = 0


class SplitBagWriter:
    """
    Write a rosbag2 v9 MCAP bag as a series of complete files.

    Guarantees: the folder is created new (``BagExistsError`` if it exists);
    after :meth:`write` returns, the message is on disk and listed in
    ``metadata.yaml`` within ``split_period_s`` (checked on each write and on
    :meth:`poll`); :meth:`close` leaves a bag that ``ros2 bag info``, rosbags and
    the mcap library read.
    """

    def __init__(self, path: str | os.PathLike, split_period_s: float = 1.0,
                 typestore: Optional[Typestore] = None,
                 custom_data: Optional[dict[str, str]] = None) -> None:
        self.path = Path(path)
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        if self.path.exists():
            raise BagExistsError(f'{self.path} exists already; a bag is never overwritten')
        self.path.mkdir(parents=True)
        self.split_period_s = float(split_period_s)
        self.typestore = typestore or jazzy_typestore()
        self._tmp = Path(tempfile.mkdtemp(prefix='.segment_', dir=self.path))
        self._topics: dict[str, _Topic] = {}
        self._defs: dict[str, tuple[str, str]] = {}
        self._files: list[dict] = []
        self._writer: Optional[Writer] = None
        self._conns: dict[str, object] = {}
        self._seg_count = 0
        self._seg_start_ns = 2**63 - 1
        self._seg_end_ns = 0
        self._seg_opened_s = 0.0
        self._index = 0
        self.closed = False
        self._write_metadata()

    # ------------------------------------------------------------------ API
    @property
    def topics(self) -> dict[str, str]:
        """Return topic name -> message type of every topic added so far."""
        return {t.name: t.msgtype for t in self._topics.values()}

    def counts(self) -> dict[str, int]:
        """Return topic name -> messages written so far (closed and open files)."""
        return {t.name: t.count for t in self._topics.values()}

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        """Declare a topic; its type must be in the Jazzy type store (KeyError if not)."""
        msgtype = ros_type_name(msgtype)
        if topic in self._topics:
            return
        if msgtype not in self.typestore.fielddefs:
            raise KeyError(f'{msgtype} is not a ROS 2 Jazzy message type')
        self._topics[topic] = _Topic(topic, msgtype, tuple(qos))
        if msgtype not in self._defs:  # computing these is slow: once per type
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            self._defs[msgtype] = (msgdef, self.typestore.hash_rihs01(msgtype))
        if self._writer is not None:
            self._add_connection(self._topics[topic])

    def write(self, topic: str, t_ns: int, raw: bytes) -> None:
        """Append one serialized (CDR) message received at ``t_ns``."""
        if self.closed:
            raise RuntimeError('bag is closed')
        if self._writer is None:
            self._open_segment()
        self._writer.write(self._conns[topic], int(t_ns), bytes(raw))
        self._topics[topic].count += 1
        self._seg_count += 1
        self._seg_start_ns = min(self._seg_start_ns, int(t_ns))
        self._seg_end_ns = max(self._seg_end_ns, int(t_ns))
        # Roll on wall time only: with a backlog, messages of different topics carry
        # times far apart, and rolling on their span would close a file per message.
        self.poll()

    def poll(self) -> None:
        """Close the open file once it is ``split_period_s`` old (call periodically)."""
        if self._writer is not None and \
                time.monotonic() - self._seg_opened_s >= self.split_period_s:
            self._close_segment()

    def close(self) -> None:
        """Close the open file, write the final metadata and remove scratch space."""
        if self.closed:
            return
        self._close_segment()
        self.closed = True
        self._write_metadata()
        shutil.rmtree(self._tmp, ignore_errors=True)

    # ------------------------------------------------------------- internals
    def _add_connection(self, topic: _Topic) -> None:
        msgdef, rihs01 = self._defs[topic.msgtype]
        self._conns[topic.name] = self._writer.add_connection(
            topic.name, topic.msgtype, msgdef=msgdef, rihs01=rihs01,
            offered_qos_profiles=list(topic.qos))

    def _open_segment(self) -> None:
        name = f'{self.path.name}_{self._index}'
        self._writer = _SegmentWriter(self._tmp / name, version=BAG_VERSION,
                                      storage_plugin=StoragePlugin.MCAP)
        for key, value in self.custom_data.items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        self._conns = {}
        for topic in self._topics.values():
            self._add_connection(topic)
        self._seg_count = 0
        self._seg_start_ns, self._seg_end_ns = 2**63 - 1, 0
        self._seg_opened_s = time.monotonic()

    def _close_segment(self) -> None:
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        writer.close_segment(self._segment_info(writer))
        name = f'{self.path.name}_{self._index}.mcap'
        seg_dir = writer.path
        os.replace(seg_dir / f'{seg_dir.name}.mcap', self.path / name)
        shutil.rmtree(seg_dir, ignore_errors=True)
        self._index += 1
        if self._seg_count:
            self._files.append({
                'path': name,
                'starting_time': {'nanoseconds_since_epoch': self._seg_start_ns},
                'duration': {'nanoseconds': max(0, self._seg_end_ns - self._seg_start_ns)},
                'message_count': self._seg_count})
        else:
            (self.path / name).unlink()
        self._write_metadata()

    def _segment_info(self, writer: Writer) -> str:
        """Return the rosbag2 metadata of one file (stored inside the MCAP file)."""
        from rosbags.rosbag2.metadata import dump_qos_v9
        name = f'{self.path.name}_{self._index}.mcap'
        start = self._seg_start_ns if self._seg_count else 0
        info = {
            'version': BAG_VERSION, 'storage_identifier': 'mcap',
            'relative_file_paths': [name],
            'duration': {'nanoseconds': max(0, self._seg_end_ns - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._seg_count,
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': c.topic, 'type': c.msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': dump_qos_v9(list(self._topics[c.topic].qos)),
                    'type_description_hash': c.digest},
                 'message_count': writer.counts[c.id]} for c in writer.connections],
            'compression_format': '', 'compression_mode': '',
            'custom_data': dict(self.custom_data) or None, 'ros_distro': 'jazzy'}
        return yaml.dump(info, Dumper=_Dumper, default_flow_style=False,
                         sort_keys=False).strip()

    def _write_metadata(self) -> None:
        """Atomically rewrite metadata.yaml listing the closed files only."""
        from rosbags.rosbag2.metadata import dump_qos_v9
        # Messages of the open file are not on disk yet: count closed files only.
        closed_counts = self._closed_counts()
        start = min((f['starting_time']['nanoseconds_since_epoch'] for f in self._files),
                    default=0)
        end = max((f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                   for f in self._files), default=0)
        info = {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'relative_file_paths': [f['path'] for f in self._files],
            'duration': {'nanoseconds': max(0, end - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(f['message_count'] for f in self._files),
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': dump_qos_v9(list(t.qos)),
                    'type_description_hash': self._defs[t.msgtype][1]},
                 'message_count': closed_counts.get(t.name, 0)}
                for t in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'files': list(self._files),
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': 'jazzy',
        }
        tmp = self.path / 'metadata.yaml.tmp'
        with open(tmp, 'w', encoding='utf-8') as stream:
            yaml.dump({'rosbag2_bagfile_information': info}, stream, Dumper=_Dumper,
                      default_flow_style=False, sort_keys=False)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, self.path / 'metadata.yaml')

    def _closed_counts(self) -> dict[str, int]:
        counts = {t.name: t.count for t in self._topics.values()}
        if self._writer is not None:
            for conn in self._writer.connections:
                counts[conn.topic] -= self._writer.counts[conn.id]
        return counts


class _SegmentWriter(Writer):
    """
    The rosbags Writer, closing its MCAP file with precomputed metadata text.

    ``Writer.close`` formats the metadata with ruamel.yaml (about 0.1 s), too
    slow to do every second; the split bag's metadata.yaml is written by
    SplitBagWriter, so only the in-file copy is needed here.
    """

    def close_segment(self, metadata_text: str) -> None:
        """Write the MCAP summary and footer; no metadata.yaml for this file."""
        storage, self.storage = self.storage, None
        storage.close(self.version, metadata_text)


def open_bag(path: str | os.PathLike) -> Reader:
    """
    Open a rosbag2 folder (or a single .mcap/.db3 file's folder) for reading.

    Raises FileNotFoundError for a missing folder, and the rosbags reader's
    errors for a damaged bag.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f'{path}: no such bag folder')
    reader = Reader(path)
    reader.open()
    return reader


def iter_raw(path: str | os.PathLike,
             topics: Optional[Sequence[str]] = None) -> Iterator[tuple[str, str, int, bytes]]:
    """
    Yield (topic, msgtype, bag time ns, raw CDR bytes) of a bag, file by file in time order.

    MCAP bags are read with the mcap library (the rosbags reader parses every
    file's QoS YAML with ruamel, about 0.3 s per file); other storages go
    through rosbags.
    """
    path = Path(path)
    info = _load_metadata(path)
    if info.get('storage_identifier') != 'mcap':
        reader = open_bag(path)
        try:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, t_ns, raw in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, t_ns, raw
        finally:
            reader.close()
        return
    from mcap.reader import make_reader
    files = [path / Path(name).name for name in info.get('relative_file_paths') or []]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise FileNotFoundError(f'{path}: bag files missing: {", ".join(missing)}')
    wanted = None if topics is None else set(topics)
    for name in files:
        with open(name, 'rb') as stream:
            reader = make_reader(stream)
            for schema, channel, message in reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted), log_time_order=True):
                msgtype = schema.name if schema is not None else ''
                yield channel.topic, msgtype, message.log_time, message.data


def _load_metadata(path: Path) -> dict:
    meta = path / 'metadata.yaml'
    if not meta.is_file():
        raise FileNotFoundError(f'{path}: not a rosbag2 folder (no metadata.yaml)')
    with open(meta, encoding='utf-8') as stream:
        data = yaml.load(stream, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader)) or {}
    info = data.get('rosbag2_bagfile_information') if isinstance(data, dict) else None
    if not isinstance(info, dict):
        raise ValueError(f'{meta}: no rosbag2_bagfile_information')
    return info


def read_messages(path: str | os.PathLike,
                  topics: Optional[Sequence[str]] = None) -> Iterator[tuple[str, int, object]]:
    """
    Yield (topic, bag time ns, deserialized message), Jazzy types, file by file.

    Uses :func:`iter_raw` (the mcap library for MCAP bags): opening a split
    bag with the rosbags Reader parses every file's QoS YAML, which takes
    seconds for a trial of a few hundred files.
    """
    store = jazzy_typestore()
    for topic, msgtype, t_ns, raw in iter_raw(path, topics):
        yield topic, t_ns, store.deserialize_cdr(raw, msgtype)
