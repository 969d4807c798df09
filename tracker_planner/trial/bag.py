"""
rosbag2 (version 9, MCAP) writing and reading around the rosbags library.

A killed recorder must lose at most about one second of data. The rosbags MCAP
writer keeps up to 1 MiB of messages in memory and writes the summary, the
footer and ``metadata.yaml`` only on close, so a SIGKILL leaves an unreadable
file. :class:`SplitBagWriter` therefore writes the bag as a sequence of small,
complete MCAP files (like ``ros2 bag record --max-bag-duration``): once the
open file's first message is ``split_period_s`` old (checked by a daemon thread
on the monotonic clock, not by the recorder's executor) it closes the file and
atomically replaces ``metadata.yaml`` by one listing every closed file. A kill
loses only the open file (plus what the recorder had not yet received).
"""

from __future__ import annotations

from dataclasses import dataclass
from io import StringIO
import json
import os
from pathlib import Path
import shutil
import tempfile
import threading
import time
from typing import Iterator, Optional, Sequence

from rosbags.interfaces import (Connection, ConnectionExtRosbag2, MessageDefinition,
                                MessageDefinitionFormat, Qos)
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
    qos_text: str
    count: int = 0
    closed: int = 0


class SplitBagWriter:
    """
    Write a rosbag2 v9 MCAP bag as a series of complete files.

    Guarantees: the folder is created new (``BagExistsError`` if it exists);
    a file is closed once its first message is ``split_period_s`` old (checked
    on each :meth:`write`, on :meth:`poll`, and from a daemon thread on
    ``time.monotonic`` after :meth:`start_rolling`, so a busy or starved
    executor cannot delay it); ``metadata.yaml`` is replaced atomically and
    lists exactly the closed files at every moment; memory does not grow with
    the number of files beyond one short text line each; :meth:`close` leaves
    a bag that ``ros2 bag info``, rosbags and the mcap library read. All
    methods are thread-safe.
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
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._topics: dict[str, _Topic] = {}
        self._defs: dict[str, tuple[str, str]] = {}
        # One JSON line per closed file (its name and its 'files' entry): nothing else
        # is kept per file.
        self._file_paths: list[str] = []
        self._file_entries: list[str] = []
        self._closed_total = 0
        self._closed_start_ns = 2**63 - 1
        self._closed_end_ns = 0
        self._writer: Optional[_SegmentWriter] = None
        self._conns: dict[str, object] = {}
        self._seg_count = 0
        self._seg_start_ns = 2**63 - 1
        self._seg_end_ns = 0
        self._seg_opened_s = 0.0
        self._index = 0
        self.closed = False
        self.roll_error: Optional[BaseException] = None
        self._write_metadata()

    # ------------------------------------------------------------------ API
    @property
    def topics(self) -> dict[str, str]:
        """Return topic name -> message type of every topic added so far."""
        with self._lock:
            return {t.name: t.msgtype for t in self._topics.values()}

    @property
    def file_count(self) -> int:
        """Return the number of closed (listed) bag files."""
        with self._lock:
            return len(self._file_paths)

    def counts(self) -> dict[str, int]:
        """Return topic name -> messages written so far (closed and open files)."""
        with self._lock:
            return {t.name: t.count for t in self._topics.values()}

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> None:
        """Declare a topic; its type must be in the Jazzy type store (KeyError if not)."""
        msgtype = ros_type_name(msgtype)
        with self._lock:
            if topic in self._topics:
                return
            if msgtype not in self.typestore.fielddefs:
                raise KeyError(f'{msgtype} is not a ROS 2 Jazzy message type')
            if msgtype not in self._defs:  # computing these is slow: once per type
                msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
                self._defs[msgtype] = (msgdef, self.typestore.hash_rihs01(msgtype))
            self._topics[topic] = _Topic(topic, msgtype, tuple(qos), _qos_text(qos))
            if self._writer is not None:
                self._add_connection(self._topics[topic])

    def write(self, topic: str, t_ns: int, raw: bytes) -> None:
        """Append one serialized (CDR) message received at ``t_ns``."""
        t_ns = int(t_ns)
        with self._lock:
            if self.closed:
                raise RuntimeError('bag is closed')
            if self._writer is None:
                self._open_segment()
            self._writer.write_fast(self._conns[topic], t_ns, bytes(raw))
            self._topics[topic].count += 1
            self._seg_count += 1
            self._seg_start_ns = min(self._seg_start_ns, t_ns)
            self._seg_end_ns = max(self._seg_end_ns, t_ns)
            # Roll on wall time only: with a backlog, messages of different topics carry
            # times far apart, and rolling on their span would close a file per message.
            self.poll()

    def poll(self) -> None:
        """Close the open file once its first message is ``split_period_s`` old."""
        with self._lock:
            if self._writer is not None and \
                    time.monotonic() - self._seg_opened_s >= self.split_period_s:
                self._close_segment()

    def start_rolling(self) -> None:
        """Poll from a daemon thread every ``split_period_s / 5`` until :meth:`close`."""
        with self._lock:
            if self._thread is not None or self.closed:
                return
            self._thread = threading.Thread(target=self._roll_loop, name='bag_roller',
                                            daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Close the open file, write the final metadata and remove scratch space."""
        self._stop.set()
        with self._lock:
            if self.closed:
                return
            self._close_segment()
            self.closed = True
            self._write_metadata(durable=True)
            shutil.rmtree(self._tmp, ignore_errors=True)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)

    # ------------------------------------------------------------- internals
    def _roll_loop(self) -> None:
        period_s = max(0.01, self.split_period_s / 5.0)
        while not self._stop.wait(period_s):
            try:
                self.poll()
            except Exception as exc:  # noqa: B902 - kept for the owner; writes still poll
                self.roll_error = exc
                return

    def _add_connection(self, topic: _Topic) -> None:
        msgdef, rihs01 = self._defs[topic.msgtype]
        self._conns[topic.name] = self._writer.add_connection_fast(
            topic.name, topic.msgtype, msgdef, rihs01, topic.qos, topic.qos_text)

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
        if self._seg_count:
            os.replace(seg_dir / f'{seg_dir.name}.mcap', self.path / name)
            self._index += 1  # an empty file is dropped and its name used again
            for conn in writer.connections:
                self._topics[conn.topic].closed += writer.counts[conn.id]
            start, end = self._seg_start_ns, self._seg_end_ns
            self._closed_total += self._seg_count
            self._closed_start_ns = min(self._closed_start_ns, start)
            self._closed_end_ns = max(self._closed_end_ns, end)
            self._file_paths.append(json.dumps(name))
            self._file_entries.append(json.dumps({
                'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': max(0, end - start)},
                'message_count': self._seg_count}))
        shutil.rmtree(seg_dir, ignore_errors=True)
        if self._seg_count:
            self._write_metadata()

    def _topics_info(self, counts: dict[str, int]) -> list[dict]:
        return [{'topic_metadata': {
                    'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': _dump_qos(t.qos),
                    'type_description_hash': self._defs[t.msgtype][1]},
                 'message_count': counts.get(t.name, 0)}
                for t in self._topics.values() if t.name in counts]

    def _segment_info(self, writer: '_SegmentWriter') -> str:
        """Return the rosbag2 metadata of one file (stored inside the MCAP file)."""
        start = self._seg_start_ns if self._seg_count else 0
        counts = {c.topic: writer.counts[c.id] for c in writer.connections}
        info = {
            'version': BAG_VERSION, 'storage_identifier': 'mcap',
            'relative_file_paths': [f'{self.path.name}_{self._index}.mcap'],
            'duration': {'nanoseconds': max(0, self._seg_end_ns - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._seg_count,
            'topics_with_message_count': self._topics_info(counts),
            'compression_format': '', 'compression_mode': '',
            'custom_data': dict(self.custom_data) or None, 'ros_distro': 'jazzy'}
        # JSON is YAML: a C-speed dump instead of PyYAML's Python representer.
        return json.dumps(info, ensure_ascii=False)

    def _write_metadata(self, durable: bool = False) -> None:
        """
        Atomically replace metadata.yaml by one listing the closed files only.

        It is written as JSON (a YAML subset, read by rosbag2, rosbags and
        PyYAML), the per-file lines prerendered, so a rewrite costs
        milliseconds even after thousands of files. ``durable`` adds an fsync
        (a SIGKILL of the process cannot lose page-cache writes anyway).
        """
        start = self._closed_start_ns if self._closed_total else 0
        end = self._closed_end_ns if self._closed_total else 0
        counts = {t.name: t.closed for t in self._topics.values()}
        head = {
            'version': BAG_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': max(0, end - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._closed_total,
            'topics_with_message_count': self._topics_info(counts),
            'compression_format': '',
            'compression_mode': '',
            'custom_data': dict(self.custom_data) or None,
            'ros_distro': 'jazzy',
        }
        text = ''.join((
            '{"rosbag2_bagfile_information": ',
            json.dumps(head, indent=1, ensure_ascii=False)[:-1].rstrip(),
            ',\n "relative_file_paths": [\n  ', ',\n  '.join(self._file_paths),
            '],\n "files": [\n  ', ',\n  '.join(self._file_entries), ']\n}}\n'))
        tmp = self.path / 'metadata.yaml.tmp'
        with open(tmp, 'w', encoding='utf-8') as stream:
            stream.write(text)
            if durable:
                stream.flush()
                os.fsync(stream.fileno())
        os.replace(tmp, self.path / 'metadata.yaml')


def _dump_qos(qos: Sequence[Qos]) -> list:
    from rosbags.rosbag2.metadata import dump_qos_v9
    return dump_qos_v9(list(qos))


def _qos_text(qos: Sequence[Qos]) -> str:
    """Return the QoS text rosbags stores in an MCAP channel (its own ruamel format)."""
    from ruamel.yaml import YAML
    stream = StringIO()
    yaml_out = YAML(typ='safe')
    yaml_out.default_flow_style = False
    yaml_out.dump(_dump_qos(qos), stream)
    return stream.getvalue().strip()


class _SegmentWriter(Writer):
    """
    The rosbags Writer, with the per-file work of a split bag made cheap.

    ``Writer.close`` formats the metadata with ruamel.yaml (about 0.1 s) and
    ``Writer.add_connection`` formats the QoS with it (about 1 ms a topic),
    too slow to do several times a second; the QoS text is made once per
    topic and the split bag's metadata.yaml is written by SplitBagWriter, so
    only the in-file copy is needed here.
    """

    def add_connection_fast(self, topic: str, msgtype: str, msgdef: str, rihs01: str,
                            qos: Sequence[Qos], qos_text: str) -> Connection:
        """Add a connection like ``Writer.add_connection``, the QoS text given."""
        fmt = MessageDefinitionFormat.IDL if msgdef.startswith('=' * 80 + '\nIDL: ') \
            else MessageDefinitionFormat.MSG
        conn = Connection(
            id=len(self.connections) + 1, topic=topic, msgtype=msgtype,
            msgdef=MessageDefinition(fmt, msgdef), digest=rihs01, msgcount=0,
            ext=ConnectionExtRosbag2(serialization_format='cdr',
                                     offered_qos_profiles=list(qos)),
            owner=self)
        if msgtype not in self.added_types:
            self.storage.add_msgtype(conn)
            self.added_types.add(msgtype)
        self.storage.add_connection(conn, qos_text)
        self.connections.append(conn)
        self.counts[conn.id] = 0
        return conn

    def write_fast(self, conn: Connection, t_ns: int, raw: bytes) -> None:
        """Write one message to a connection of this file (no per-write list search)."""
        self.storage.write(conn, t_ns, raw)
        self.counts[conn.id] += 1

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
