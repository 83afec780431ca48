"""What is readable of a damaged bag (``analyze --salvage``), always saying how much.

* **mcap**: chunk by chunk, each checked against its CRC (a damaged chunk is skipped and counted). The chunks are
  located through the summary's chunk index when the file's end is intact; a file without a readable summary
  (truncated: no footer, or a damaged end) is read in sequence with the mcap library's stream reader, up to
  where the file ends or to the first damaged record frame, and the log says at which byte of how many; a chunk
  cut by the end of the file is lost (its CRC cannot be checked).
* **sqlite3**: the ``messages`` table read range of rows by range of rows; a range that meets a damaged page is
  read row by row, the rows that cannot be read are skipped and counted, and reading goes on past the damage.
* A bag that cannot be opened whole (a truncated mcap) takes its topics from ``metadata.yaml`` (types and the
  counts recorded, against which the reader then says how much was read), or, for a bare ``.mcap`` file, from
  the channel records that can be read.
"""

from __future__ import annotations

from io import BytesIO
from pathlib import Path
from typing import Any, Iterator

from .bag_format import TopicInfo, describe_error, typestore
from .errors import BagError
from .joint_samples import RepairLog

SQLITE_BLOCK_ROWS = 512  # rows read per query; a range that fails is read row by row

Salvaged = Iterator[tuple[str, Any, int]]  # (topic, message, record time [ns])


def storage_files(path: Path) -> tuple[str, list[Path]]:
    """The storage (``mcap``, ``sqlite3`` or '' when neither) and the files of the bag at ``path``."""
    files = sorted(path.iterdir()) if path.is_dir() else [path]
    mcaps = [f for f in files if f.suffix == ".mcap"]
    db3s = [f for f in files if f.suffix == ".db3"]
    if mcaps and not db3s:
        return "mcap", mcaps
    if db3s and not mcaps:
        return "sqlite3", db3s
    return "", []


def salvage(path: Path, topics: set[str], log: RepairLog) -> Salvaged:
    """The readable messages of ``topics`` in the bag at ``path`` (see the module docstring), in record order
    within each file."""
    storage, files = storage_files(path)
    for file in files:
        yield from (salvage_mcap if storage == "mcap" else salvage_sqlite)(file, topics, log)


def salvage_topics(path: Path) -> list[TopicInfo]:
    """Topics of a bag that cannot be opened whole: from ``metadata.yaml``, else from the mcap channel records."""
    import yaml

    meta = path / "metadata.yaml" if path.is_dir() else None
    if meta is not None and meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]["topics_with_message_count"]
            return sorted((TopicInfo(t["topic_metadata"]["name"], t["topic_metadata"]["type"], int(t["message_count"]))
                           for t in info), key=lambda t: t.name)
        except (yaml.YAMLError, KeyError, TypeError, ValueError) as err:
            msg = f"bag {path}: metadata.yaml unreadable ({describe_error(err)})"
            raise BagError(msg) from err
    storage, files = storage_files(path)
    if storage != "mcap":
        return []
    decoder = _McapDecoder(set(), RepairLog(str(path)))
    with files[0].open("rb") as stream:
        for _ in _read_in_sequence(stream, files[0], decoder, None):  # no topic wanted: channels only
            pass
    return sorted((TopicInfo(topic, msgtype, 0) for topic, msgtype in decoder.channels.values()), key=lambda t: t.name)


class _McapDecoder:
    """Decodes mcap records (chunks opened and CRC-checked) into the messages of ``topics``."""

    def __init__(self, topics: set[str], log: RepairLog) -> None:
        self.topics = topics
        self.log = log
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str]] = {}  # id -> (topic, type)
        self.skipped = 0  # damaged chunks
        self.typestore = typestore()

    def decode(self, records: Iterator[Any]) -> Salvaged:
        from mcap.records import Channel, Chunk, Message, Schema
        from mcap.stream_reader import breakup_chunk

        for record in records:
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:  # CRC mismatch, or records inside the chunk that do not parse
                    self.skipped += 1
                    continue
                yield from self.decode(iter(inner))
            elif isinstance(record, Schema):
                self.schemas[record.id] = record.name
            elif isinstance(record, Channel):
                self.channels[record.id] = (record.topic, self.schemas.get(record.schema_id, ""))
            elif isinstance(record, Message) and record.channel_id in self.channels:
                topic, msgtype = self.channels[record.channel_id]
                if topic in self.topics:
                    try:
                        message = self.typestore.deserialize_cdr(record.data, msgtype)
                    except Exception:
                        self.log.add("salvage: undecodable messages skipped")
                        continue
                    yield topic, message, int(record.log_time)


def salvage_mcap(path: Path, topics: set[str], log: RepairLog) -> Salvaged:
    """The readable messages of ``topics`` in the mcap file ``path`` (see the module docstring)."""
    from mcap.reader import make_reader

    decoder = _McapDecoder(topics, log)
    with path.open("rb") as stream:
        try:
            summary = make_reader(stream).get_summary()
        except Exception:
            summary = None
        if summary is not None and summary.chunk_indexes:
            yield from _read_indexed(stream, summary, decoder)
        else:
            log.add(f"salvage: {path.name} has no readable summary (truncated, or its end is damaged): read in "
                    "sequence up to the first damage")
            yield from _read_in_sequence(stream, path, decoder, log)
    if decoder.skipped:
        log.add(f"salvage: {decoder.skipped} damaged chunk(s) of {path.name} skipped (CRC mismatch)")


def _read_indexed(stream: Any, summary: Any, decoder: _McapDecoder) -> Salvaged:
    """Every chunk of the summary's index, in time order, each read alone (a damaged one does not stop it)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    decoder.schemas.update({k: v.name for k, v in summary.schemas.items()})
    decoder.channels.update({k: (c.topic, decoder.schemas.get(c.schema_id, "")) for k, c in summary.channels.items()})
    for index in sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset)):
        stream.seek(index.chunk_start_offset)
        frame = BytesIO(stream.read(index.chunk_length))
        try:  # the chunk record alone (the frame holds nothing after it)
            chunk = next(iter(StreamReader(frame, skip_magic=True, emit_chunks=True).records))
        except Exception:
            chunk = None
        if not isinstance(chunk, Chunk):
            decoder.log.add("salvage: damaged chunk frames skipped")
            continue
        yield from decoder.decode(iter([chunk]))


def _read_in_sequence(stream: Any, path: Path, decoder: _McapDecoder, log: RepairLog | None) -> Salvaged:
    """The records from the file's start, in sequence (no seeking), until its end or a damaged record frame."""
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    size = path.stat().st_size
    stream.seek(0)
    try:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Footer):
                return
            yield from decoder.decode(iter([record]))
    except Exception as err:  # the file ends inside a record, or a record frame is damaged
        if log is None:
            return
        where = stream.tell()
        if where >= size:
            log.add(f"salvage: {path.name} ends inside a record after {size} bytes (truncated): read up to there; "
                    "the chunk it cuts is lost (its CRC cannot be checked)")
        else:
            log.add(f"salvage: reading of {path.name} stopped at a damaged record at byte {where} of {size} "
                    f"({where / max(size, 1):.0%}; {describe_error(err)})")


def salvage_sqlite(path: Path, topics: set[str], log: RepairLog) -> Salvaged:
    """The readable messages of ``topics`` in the rosbag2 sqlite3 file ``path`` (see the module docstring)."""
    import sqlite3

    ts = typestore()
    try:
        connection = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        kinds = {tid: (name, kind) for tid, name, kind in connection.execute("SELECT id, name, type FROM topics")
                 if name in topics}
        first, last = connection.execute("SELECT MIN(id), MAX(id) FROM messages").fetchone()
    except sqlite3.DatabaseError as err:
        log.add(f"salvage: the topics or the message index of {path.name} are damaged ({describe_error(err)}): "
                "nothing read")
        return
    unreadable = 0
    try:
        for start in range(first or 0, (last or -1) + 1, SQLITE_BLOCK_ROWS):
            rows, lost = _sqlite_rows(connection, start, min(start + SQLITE_BLOCK_ROWS - 1, last))
            unreadable += lost
            for topic_id, t_ns, data in rows:
                if topic_id not in kinds:
                    continue
                topic, kind = kinds[topic_id]
                try:
                    message = ts.deserialize_cdr(bytes(data), kind)
                except Exception:
                    log.add("salvage: undecodable messages skipped")
                    continue
                yield topic, message, int(t_ns)
    finally:
        connection.close()
    if unreadable:
        log.add(f"salvage: {unreadable} message row(s) of {path.name} on damaged pages skipped, read past them")


def _sqlite_rows(connection: Any, first: int, last: int) -> tuple[list[tuple[int, int, bytes]], int]:
    """Rows ``first``..``last`` of ``messages`` as (topic_id, timestamp, data), and how many could not be read."""
    import sqlite3

    query = "SELECT topic_id, timestamp, data FROM messages WHERE id BETWEEN ? AND ? ORDER BY id"
    try:
        return connection.execute(query, (first, last)).fetchall(), 0
    except sqlite3.DatabaseError:
        pass
    rows, lost = [], 0
    for row_id in range(first, last + 1):
        try:
            rows += connection.execute(query, (row_id, row_id)).fetchall()
        except sqlite3.DatabaseError:
            lost += 1
    return rows, lost
