"""Reading quadfail's rosbag2 MCAP bags, whole or torn: shared by `bag recover` and `replay`.

A bag is a directory holding metadata.yaml and one or more `<name>_<i>.mcap` files (see writer.py).
Everything here reads the MCAP sequentially with mcap's stream reader, chunk by chunk, so a file
whose tail was torn by a crash (no summary, no footer, half a chunk) yields every record up to the
last complete chunk and then says where and why it stopped; a chunk whose CRC does not match is
treated as the start of the torn tail.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import InvalidMagic
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from quadfail_bag.writer import QosProfile
from quadfail_core.errors import UserError

ROS2_PROFILE = "ros2"
METADATA_FILE = "metadata.yaml"


class NotABagError(UserError, ValueError):
    """The path is not a rosbag2 MCAP bag (what it is instead is in the message)."""


# --- the bag directory ------------------------------------------------------------------------

def _file_index(path: Path) -> tuple[int, str]:
    m = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(m.group(1)) if m else 0, path.name)


def torn_bag_error(path: Path, why: str) -> NotABagError:
    """The refusal every bag command gives a bag whose recorder did not close it."""
    return NotABagError(f"{path} is incomplete ({why}; the recorder did not close it): "
                        f"run `quadfail bag recover {bag_directory(path)}` first")


def bag_directory(bag: Path | str) -> Path:
    """The bag's directory; a path to one of its .mcap files names the directory it lies in."""
    bag = Path(bag)
    if not bag.exists():
        raise NotABagError(f"{bag}: no such file or directory")
    if bag.is_file():
        if bag.suffix == ".mcap":
            return bag.parent
        raise NotABagError(f"{bag} is a file, not a rosbag2 bag (a bag is a directory with metadata.yaml "
                           f"and .mcap files)")
    return bag


def read_metadata_yaml(bag_dir: Path) -> dict | None:
    """rosbag2_bagfile_information from metadata.yaml, None if there is none; NotABagError if it is not one."""
    path = bag_dir / METADATA_FILE
    if not path.exists():
        return None
    try:
        info = yaml.safe_load(path.read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, TypeError, KeyError) as exc:
        raise NotABagError(f"{path} is not rosbag2 metadata ({type(exc).__name__}: {exc})") from exc
    if info.get("storage_identifier") != "mcap":
        raise NotABagError(f"{path}: storage {info.get('storage_identifier')!r}; only mcap bags are supported")
    return info


def mcap_files(bag: Path | str) -> list[Path]:
    """The bag's MCAP files in order: those metadata.yaml names, else every *.mcap in the directory."""
    bag_dir = bag_directory(bag)
    info = read_metadata_yaml(bag_dir)
    if info is not None and info.get("relative_file_paths"):
        files = [bag_dir / f for f in info["relative_file_paths"]]
        missing = [f.name for f in files if not f.exists()]
        if missing:
            raise NotABagError(f"{bag_dir}: metadata.yaml names files that are not there: {', '.join(missing)}")
        return files
    files = sorted((p for p in bag_dir.glob("*.mcap") if p.is_file()), key=_file_index)
    if not files:
        raise NotABagError(f"{bag_dir} is not a rosbag2 bag: no metadata.yaml and no .mcap file in it")
    return files


# --- one MCAP file, sequentially --------------------------------------------------------------

@dataclass
class ChunkContents:
    """One complete chunk: the schemas, channels and messages inside it, in file order."""

    records: list
    chunk: Chunk

    @property
    def messages(self) -> list[Message]:
        return [r for r in self.records if isinstance(r, Message)]


@dataclass
class Scan:
    """Reads one MCAP file front to back; after `records()` is exhausted the fields below say how it ended."""

    path: Path
    header: Header | None = None
    complete: bool = False  # the footer and the closing magic were read
    data_end_seen: bool = False
    torn: str | None = None  # why reading stopped before the footer
    good_bytes: int = 0  # bytes of the file up to the end of the last record read whole
    file_bytes: int = 0
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        self.file_bytes = self.path.stat().st_size
        with open(self.path, "rb") as f:
            magic = f.read(8)
        if magic != b"\x89MCAP0\r\n":
            raise NotABagError(f"{self.path} is not an MCAP file (it does not start with the MCAP magic)")

    def records(self) -> Iterator[Header | Metadata | Attachment | ChunkContents | Schema | Channel | Message]:
        """Data-section records: Header, Metadata, Attachment, each complete chunk as ChunkContents, and
        Schema/Channel/Message written outside chunks. Stops quietly at a torn tail (see `torn`)."""
        with open(self.path, "rb") as f:
            reader = StreamReader(f, emit_chunks=True, record_size_limit=self.file_bytes)
            stream = reader._stream  # its byte count marks the end of each record read whole
            it = reader.records
            footer_seen = False
            record: McapRecord | ChunkContents
            while True:
                try:
                    record = next(it)
                    if isinstance(record, Chunk):
                        record = ChunkContents(breakup_chunk(record, validate_crc=True), record)
                except StopIteration:
                    self.complete = footer_seen
                    break
                except Exception as exc:  # a record cut short or garbled by the crash: the torn tail
                    if isinstance(exc, InvalidMagic) and self.good_bytes == 0:
                        raise NotABagError(f"{self.path} is not an MCAP file (bad magic)") from exc
                    self.torn = f"{type(exc).__name__}: {exc}".rstrip(": ")
                    break
                self.good_bytes = stream.count
                if isinstance(record, Header):
                    self.header = record
                    if record.profile != ROS2_PROFILE:
                        raise NotABagError(f"{self.path}: MCAP profile {record.profile!r}, not {ROS2_PROFILE!r}: "
                                           f"not a rosbag2 bag")
                    yield record
                    continue
                if self.header is None:
                    raise NotABagError(f"{self.path}: the MCAP file does not begin with a header record")
                if isinstance(record, (DataEnd,)):
                    self.data_end_seen = True
                    continue
                if isinstance(record, Footer):
                    footer_seen = True
                    continue
                if self.data_end_seen:
                    continue  # the summary section repeats what the data section held
                if isinstance(record, ChunkContents):
                    for r in record.records:
                        self._note(r)
                    yield record
                elif isinstance(record, (Schema, Channel)):
                    self._note(record)
                    yield record
                elif isinstance(record, (Message, Metadata, Attachment)):
                    yield record
                # MessageIndex records are rebuilt by the writer; nothing else matters for the data
        if self.complete:
            self.good_bytes = self.file_bytes
        elif self.header is None:
            raise NotABagError(f"{self.path} ends before its MCAP header record is complete ({self.torn or 'empty'}): "
                               f"the recorder stopped before it wrote anything; there is nothing to recover")

    def _note(self, record) -> None:
        if isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)


def iter_messages(scan_records) -> Iterator[Message]:
    for record in scan_records:
        if isinstance(record, ChunkContents):
            yield from record.messages
        elif isinstance(record, Message):
            yield record


# --- channels as topics ------------------------------------------------------------------------

def channel_qos(channel: Channel) -> list[QosProfile]:
    """offered_qos_profiles from the channel metadata, as writer.QosProfile (empty if absent or unreadable)."""
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        profiles = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    out = []
    for p in profiles or []:
        if not isinstance(p, dict):
            continue
        try:
            depth = int(p.get("depth", 0))
        except (TypeError, ValueError):
            depth = 0
        out.append(QosProfile(history=str(p.get("history", "keep_last")), depth=depth,
                              reliability=str(p.get("reliability", "reliable")),
                              durability=str(p.get("durability", "volatile"))))
    return out


@dataclass
class RecordedMessage:
    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass
class TopicInfo:
    name: str
    type_name: str
    qos: list[QosProfile]
    type_hash: str
    count: int = 0


@dataclass
class Bag:
    """A complete bag, read whole into memory (quadfail bags are small: a minute of flight is about 1 MB)."""

    directory: Path
    topics: dict[str, TopicInfo]
    messages: list[RecordedMessage]  # in log-time order (stable: file order among equal times)
    metadata: dict[str, dict[str, str]]
    start_ns: int
    end_ns: int


def load_bag(bag: Path | str, topics: set[str] | None = None, require_complete: bool = True) -> Bag:
    """Every message of the bag (or of `topics`); NotABagError for what is not a bag, and for a bag whose
    MCAP was torn by a crash unless require_complete is False (then its readable part)."""
    files = mcap_files(bag)
    directory = bag_directory(bag)
    topic_info: dict[str, TopicInfo] = {}
    messages: list[RecordedMessage] = []
    metadata: dict[str, dict[str, str]] = {}
    start = end = None
    for path in files:
        scan = Scan(path)
        for record in scan.records():
            if isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
                continue
            for msg in iter_messages([record]):
                channel = scan.channels.get(msg.channel_id)
                if channel is None:
                    continue
                if channel.topic not in topic_info:
                    schema = scan.schemas.get(channel.schema_id)
                    topic_info[channel.topic] = TopicInfo(channel.topic, schema.name if schema else "",
                                                          channel_qos(channel),
                                                          channel.metadata.get("topic_type_hash", ""))
                topic_info[channel.topic].count += 1
                start = msg.log_time if start is None else min(start, msg.log_time)
                end = msg.log_time if end is None else max(end, msg.log_time)
                if topics is None or channel.topic in topics:
                    messages.append(RecordedMessage(channel.topic, topic_info[channel.topic].type_name, msg.log_time,
                                                    msg.publish_time, msg.sequence, msg.data))
        for channel in scan.channels.values():  # topics with no message
            if channel.topic not in topic_info:
                schema = scan.schemas.get(channel.schema_id)
                topic_info[channel.topic] = TopicInfo(channel.topic, schema.name if schema else "",
                                                      channel_qos(channel), channel.metadata.get("topic_type_hash", ""))
        if require_complete and not scan.complete:
            raise torn_bag_error(path, scan.torn or "no footer")
    messages.sort(key=lambda m: m.log_time_ns)
    return Bag(directory, topic_info, messages, metadata, start or 0, end or 0)
