"""rosbag2 (Jazzy) bag writer: a folder with ``<name>_0.mcap`` and ``metadata.yaml`` (v9).

The MCAP file is what rosbag2's mcap storage plugin writes: profile ``ros2``, one ``ros2msg``
schema per type holding the complete concatenated definition, ``cdr`` channels whose metadata
carries ``offered_qos_profiles`` (YAML) and ``topic_type_hash`` (RIHS01), a ``rosbag2``
metadata record with the bag metadata as ``serialized_metadata`` (written when the file is
opened and again before it is closed; readers take the last), zstd-compressed chunks with
message indexes and a full summary.  ``metadata.yaml`` is written on :meth:`close`.

The MCAP file itself is written by foxglove-sdk's writer (:mod:`.mcap_backends`; the
``mcap`` package's where a caller needs publish times other than the log times).

Example::

    with Rosbag2Writer("bags/run1", discard_on_error=True) as bag:
        bag.add_contract_topics()
        bag.write(WHEEL_STATES, serialize(wheel_states(t, p, v, e)), t)
"""

from __future__ import annotations

import os
import struct
import weakref
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from rclpy.qos import QoSProfile

from epw_bag import metadata_yaml as _yaml
from epw_bag.errors import BagError
from epw_bag.mcap_backends import BACKENDS, COMPRESSIONS, Backend, default_backend, open_backend
from epw_core.validate import choice, integer
from epw_msgs_py import msgdefs
from epw_msgs_py.codec import fixed_length, serialize
from epw_msgs_py.contract import TOPICS, offered_qos_profiles
from epw_msgs_py.convert import message_class
from epw_msgs_py.errors import ContractError, DefinitionError

__all__ = ["Rosbag2Writer", "bag_metadata", "metadata_yaml", "METADATA_FILE", "ROS_DISTRO"]

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
NO_MESSAGES_START = 2**63 - 1
"""``starting_time`` rosbag2 writes for a bag (or file) without messages."""

try:
    from importlib.metadata import version as _pkg_version

    _LIBRARY = f"epw_msgs_py {_pkg_version('epw-sil')} (rosbag2 {ROS_DISTRO} layout)"
except Exception:  # pragma: no cover - running from a tree that is not installed
    _LIBRARY = f"epw_msgs_py (rosbag2 {ROS_DISTRO} layout)"

QosArg = QoSProfile | Iterable[QoSProfile] | Sequence[Mapping[str, Any]] | None


def _time_span(start: int | None, end: int | None) -> tuple[dict[str, int], dict[str, int]]:
    if start is None or end is None:
        return {"nanoseconds_since_epoch": NO_MESSAGES_START}, {"nanoseconds": 0}
    return {"nanoseconds_since_epoch": start}, {"nanoseconds": end - start}


def bag_metadata(
    *,
    files: Sequence[Mapping[str, Any]],
    topics: Sequence[Mapping[str, Any]],
    custom_data: Mapping[str, str] | None = None,
    ros_distro: str = ROS_DISTRO,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (metadata v9) in rosbag2's key order.

    ``files``: per MCAP file ``path`` (relative to the bag folder), ``message_count``,
    ``start``/``end`` (first/last log time in ns, None if empty).  ``topics``: per topic
    ``name, type, serialization_format, offered_qos_profiles`` (list of profile maps),
    ``type_description_hash, message_count``.
    """
    starts = [f["start"] for f in files if f.get("start") is not None]
    ends = [f["end"] for f in files if f.get("end") is not None]
    start, duration = _time_span(min(starts) if starts else None, max(ends) if ends else None)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": duration,
        "starting_time": start,
        "message_count": sum(int(f["message_count"]) for f in files),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t["name"],
                    "type": t["type"],
                    "serialization_format": t.get("serialization_format", "cdr"),
                    "offered_qos_profiles": list(t.get("offered_qos_profiles") or []),
                    "type_description_hash": t.get("type_description_hash", ""),
                },
                "message_count": int(t["message_count"]),
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [str(f["path"]) for f in files],
        "files": [
            {
                "path": str(f["path"]),
                "starting_time": _time_span(f.get("start"), f.get("end"))[0],
                "duration": _time_span(f.get("start"), f.get("end"))[1],
                "message_count": int(f["message_count"]),
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def metadata_yaml(info: Mapping[str, Any]) -> str:
    """The text of ``metadata.yaml`` for a ``rosbag2_bagfile_information`` mapping."""
    return _yaml.dump({"rosbag2_bagfile_information": dict(info)}) + "\n"


def write_metadata_file(bag_dir: Path, info: Mapping[str, Any]) -> Path:
    """Write ``bag_dir/metadata.yaml`` atomically (temp file + rename)."""
    target = Path(bag_dir) / METADATA_FILE
    tmp = target.with_name(METADATA_FILE + ".tmp")
    tmp.write_text(metadata_yaml(info), encoding="utf-8")
    os.replace(tmp, target)
    return target


class _Topic:
    __slots__ = ("name", "type", "put", "seq", "qos", "hash", "fmt", "size", "cls")

    def __init__(self, name: str, type_name: str, put: Any, qos: list[dict[str, Any]],
                 type_hash: str, fmt: str) -> None:
        self.name, self.type, self.put, self.seq = name, type_name, put, 0
        self.qos, self.hash, self.fmt = qos, type_hash, fmt
        self.size = _fixed_size(type_name) if fmt == "cdr" else None
        self.cls: type | None = None


def _fixed_size(type_name: str) -> int | None:
    """CDR size of a type without strings or sequences (e.g. Float64: 12 bytes), to catch
    bytes of another type written to its topic; None if unknown or variable."""
    try:
        return fixed_length(message_class(type_name))
    except DefinitionError:
        return None


class Rosbag2Writer:
    """Writes one rosbag2 bag folder ``bag_dir`` (must not exist, or be empty).

    ``compression``: ``"zstd"`` (chunk compression inside the MCAP file, the default),
    ``"lz4"`` or ``"none"``; ``chunk_size``: uncompressed bytes per chunk.
    ``discard_on_error``: a ``with`` block left by an exception calls :meth:`abort` instead
    of :meth:`close`.  ``custom_data`` goes to metadata ``custom_data`` (str -> str);
    ``ros_distro`` to ``ros_distro``.  ``backend``: the MCAP writer (:mod:`.mcap_backends`):
    ``"foxglove"`` (default, or ``$EPW_BAG_WRITER``), ``"mcap"`` (needed for publish
    times other than the log times, and to have channels without messages in the file).
    Not thread-safe.
    """

    def __init__(
        self,
        bag_dir: str | os.PathLike[str],
        *,
        compression: str = "zstd",
        chunk_size: int = 768 * 1024,
        discard_on_error: bool = False,
        custom_data: Mapping[str, str] | None = None,
        ros_distro: str = ROS_DISTRO,
        backend: str | None = None,
    ) -> None:
        choice("compression", compression, COMPRESSIONS, error=BagError)
        backend = default_backend() if backend is None else backend
        choice("backend", backend, BACKENDS, error=BagError)
        if not isinstance(ros_distro, str):
            raise BagError(f"ros_distro={ros_distro!r}: must be a string ('' = none named, "
                           "as a recovered bag whose source named none)")
        if custom_data and not all(
            isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()
        ):
            raise BagError(f"custom_data={dict(custom_data)!r}: keys and values must be str")
        self.path = Path(bag_dir)
        self.discard_on_error = discard_on_error
        self.custom_data = dict(custom_data or {})
        self.ros_distro = ros_distro
        self.backend = backend
        if self.path.exists():
            if not self.path.is_dir() or any(self.path.iterdir()):
                raise BagError(f"{self.path}: already exists and is not an empty folder")
            self._created_dir = False
        else:
            try:
                self.path.mkdir(parents=True)
            except OSError as err:
                raise BagError(f"{self.path}: cannot create bag folder ({err})") from err
            self._created_dir = True
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._finished = False
        self._start: int | None = None  # first and last log time (ns)
        self._end: int | None = None
        integer("chunk_size", chunk_size, lo=1024, error=BagError)
        try:
            self._w: Backend = open_backend(backend, self.mcap_path, profile="ros2",
                                            library=_LIBRARY, compression=compression,
                                            chunk_size=chunk_size)
            self._log_only = self._w.log_only
            self._w.add_metadata("rosbag2", {"serialized_metadata": self._serialized()})
        except BaseException as err:
            self._remove_files()
            if isinstance(err, OSError):
                raise BagError(f"{self.mcap_path}: cannot create ({err})") from err
            raise
        # A writer dropped without close() or abort() (e.g. an exception outside a with block):
        # with discard_on_error its files are removed at garbage collection or interpreter
        # exit; otherwise the file is left without metadata.yaml for `bag_tool.py reindex`
        # (foxglove-sdk finishes it when dropped) or `recover` (the other writers).
        self._finalizer = weakref.finalize(
            self, _drop_unfinished, self._w, self.discard_on_error, self._remove_files_args()
        )

    # -- topics
    def add_topic(
        self,
        name: str,
        type_name: str,
        qos_profiles: QosArg = None,
        *,
        serialization_format: str = "cdr",
        definition: tuple[str, str | bytes] | None = None,
        type_hash: str | None = None,
        channel_metadata: Mapping[str, str] | None = None,
    ) -> None:
        """Declare topic ``name`` of ROS type ``type_name`` (``"pkg/msg/Type"``).

        ``qos_profiles``: QoSProfile(s) or rosbag2 profile maps; default: the contract's QoS
        for contract topics, else rclpy's default profile.  ``definition`` = ``(encoding,
        text)`` and ``type_hash`` override what is looked up in the installed packages (used
        when copying topics from another bag; then ``type_name`` is kept as it is, even if it
        is no ROS type, and ``("", b"")`` with type ``""`` is a channel without a schema).
        ``channel_metadata``: more MCAP channel metadata (a copied channel's), str -> str.
        Re-adding an identical topic is a no-op.
        """
        self._check_open()
        if not isinstance(name, str) or not name:
            raise BagError(f"topic name {name!r}: must be a non-empty string")
        old = self._topics.get(name)
        if old is not None:
            if old.type != type_name:
                raise BagError(f"topic {name!r} already added with type {old.type!r}")
            return
        try:
            if definition is None:
                msgdefs.split_type_name(type_name)
            if qos_profiles is None:
                spec = TOPICS.get(name)
                qos_profiles = spec.qos if spec is not None else QoSProfile(depth=10)
            qos = offered_qos_profiles(qos_profiles)
            if type_hash is None:
                type_hash = msgdefs.type_hash(type_name)
            sid = self._schemas.get(type_name)
            if sid is None:
                encoding, text = definition or msgdefs.full_definition(type_name)
                data = text if isinstance(text, bytes) else text.encode("utf-8")
                sid = 0 if not (type_name or encoding or data) else self._w.add_schema(
                    type_name, encoding, data)  # (0: schemaless)
                self._schemas[type_name] = sid
        except (DefinitionError, ContractError) as err:
            raise BagError(f"topic {name!r}: {err}") from err
        meta = {**dict(channel_metadata or {}), "offered_qos_profiles": _yaml.dump(qos),
                "topic_type_hash": type_hash}
        put = self._w.add_channel(name, serialization_format, sid, meta)
        self._topics[name] = _Topic(name, type_name, put, qos, type_hash, serialization_format)

    def add_contract_topics(self, names: Iterable[str] | None = None) -> None:
        """Declare contract topics (all of them by default) with their types and QoS."""
        for name in TOPICS if names is None else names:
            spec = TOPICS.get(name)
            if spec is None:
                raise BagError(f"{name!r} is not a contract topic")
            self.add_topic(spec.name, spec.type_name, spec.qos)

    @property
    def topics(self) -> dict[str, str]:
        """Declared topics: name -> type."""
        return {t.name: t.type for t in self._topics.values()}

    # -- messages
    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
        *, strict: bool = True,
    ) -> None:
        """Append serialized (CDR) ``data`` on ``topic`` received at ``log_time_ns`` (ns);
        ``publish_time_ns`` defaults to the log time (another one needs ``backend="mcap"``).
        Log times should not decrease.

        ``strict``: refuse bytes of the wrong size for a fixed-size type (bytes of another
        type, a bug of an offline writer); a recorder passes False to keep whatever it
        received.  Times must be integers in [0, 2**64) either way."""
        try:
            t = self._topics[topic]
        except KeyError:
            raise BagError(f"topic {topic!r} was not added to the bag") from None
        if self._finished:
            self._check_open()
        if type(data) is not bytes:
            data = _as_bytes(topic, data)
        if strict and t.size is not None and not t.size <= len(data) <= t.size + 3:
            raise BagError(
                f"topic {topic!r} is {t.type} ({t.size} CDR bytes) but got {len(data)} bytes: "
                "a message of another type?"
            )
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        elif publish_time_ns != log_time_ns and not self._w.keeps_publish_time:
            raise BagError(f"topic {topic!r}: publish_time_ns={publish_time_ns!r} differs from "
                           f"the log time: the {self.backend!r} writer cannot keep it (use "
                           "backend='mcap')")
        seq = t.seq + 1
        try:
            if self._log_only:  # foxglove: its Rust method itself (it counts sequences too)
                t.put(data, log_time_ns)
            else:
                t.put(seq, log_time_ns, publish_time_ns, data)
        except (struct.error, OverflowError, TypeError, ValueError) as err:
            raise BagError(
                f"topic {topic!r}: log_time_ns={log_time_ns!r}, publish_time_ns="
                f"{publish_time_ns!r}: times must be integers in [0, 2**64) ns ({err})"
            ) from err
        except OSError as err:
            raise BagError(f"{self.mcap_path}: write failed ({err})") from err
        t.seq = seq
        if self._start is None:
            self._start = self._end = log_time_ns
        elif log_time_ns > self._end:  # type: ignore[operator]
            self._end = log_time_ns
        elif log_time_ns < self._start:
            self._start = log_time_ns

    def write_msg(self, topic: str, msg: Any, log_time_ns: int) -> None:
        """Check that ``msg`` is of the topic's type, serialize it and :meth:`write` it."""
        t = self._topics.get(topic)
        if t is not None:
            if t.cls is None:
                try:
                    t.cls = message_class(t.type)
                except DefinitionError as err:
                    raise BagError(f"topic {topic!r}: {err}") from err
            if type(msg) is not t.cls:
                raise BagError(
                    f"topic {topic!r} is {t.type}, got a {type(msg).__module__}."
                    f"{type(msg).__name__}"
                )
        self.write(topic, serialize(msg), log_time_ns)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP Metadata record ``name`` with ``data`` (str -> str), indexed in the
        summary; e.g. a recorder's counters at the end of a run.  rosbag2 itself writes (and
        reads) only the record named ``rosbag2``, which is reserved here; other readers
        (``mcap``, Foxglove) list every record."""
        self._check_open()
        if not isinstance(name, str) or not name or name == "rosbag2":
            raise BagError(f"metadata name {name!r}: must be a non-empty string other than "
                           "'rosbag2' (the bag's own record)")
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise BagError(f"metadata {name!r}: {dict(data)!r}: keys and values must be str")
        try:
            self._w.add_metadata(name, dict(data))
        except OSError as err:
            raise BagError(f"{self.mcap_path}: write failed ({err})") from err

    def write_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """The same as :meth:`add_metadata`."""
        self.add_metadata(name, data)

    def write_attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int,
                         create_time_ns: int) -> None:
        """Write an MCAP Attachment record (indexed in the summary): e.g. a scenario file.
        rosbag2 ignores attachments; ``mcap`` and Foxglove list them."""
        self._check_open()
        if not isinstance(name, str) or not isinstance(media_type, str):
            raise BagError(f"attachment {name!r}: name and media_type must be str")
        if not isinstance(data, bytes | bytearray | memoryview):
            raise BagError(f"attachment {name!r}: data must be bytes, got "
                           f"{type(data).__name__}")
        for what, t in (("log_time_ns", log_time_ns), ("create_time_ns", create_time_ns)):
            if type(t) is not int or not 0 <= t < 2**64:
                raise BagError(f"attachment {name!r}: {what}={t!r}: must be an integer in "
                               "[0, 2**64) ns")
        try:
            self._w.add_attachment(name, media_type, bytes(data), log_time_ns, create_time_ns)
        except OSError as err:
            raise BagError(f"{self.mcap_path}: write failed ({err})") from err

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.seq for t in self._topics.values())

    # -- finishing
    def _check_open(self) -> None:
        if self._finished:
            raise BagError(f"{self.path}: the bag writer is already closed")

    def _files_and_topics(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        files = [{
            "path": self.mcap_path.name, "message_count": self.message_count,
            "start": self._start, "end": self._end,
        }]
        topics = [{
            "name": t.name, "type": t.type, "serialization_format": t.fmt,
            "offered_qos_profiles": t.qos, "type_description_hash": t.hash,
            "message_count": t.seq,
        } for t in self._topics.values()]
        return files, topics

    def _serialized(self) -> str:
        files, topics = self._files_and_topics()
        return _yaml.dump(bag_metadata(files=files, topics=topics, custom_data=self.custom_data,
                                       ros_distro=self.ros_distro))

    def close(self) -> Path:
        """Finish the MCAP file, write ``metadata.yaml``; returns the bag folder."""
        if self._finished:
            return self.path
        try:
            self._w.add_metadata("rosbag2", {"serialized_metadata": self._serialized()})
            self._w.close()
            files, topics = self._files_and_topics()
            write_metadata_file(self.path, bag_metadata(
                files=files, topics=topics, custom_data=self.custom_data,
                ros_distro=self.ros_distro))
        except OSError as err:
            raise BagError(f"{self.path}: cannot finish the bag ({err})") from err
        finally:
            self._finished = True
            self._finalizer.detach()
        return self.path

    def abort(self) -> None:
        """Discard the bag: close the file unfinished and delete everything this writer made."""
        self._finished = True
        self._finalizer.detach()
        self._w.discard()
        self._remove_files()

    def _remove_files_args(self) -> tuple[list[Path], Path | None]:
        files = [self.mcap_path, self.path / METADATA_FILE, self.path / (METADATA_FILE + ".tmp")]
        return files, self.path if self._created_dir else None

    def _remove_files(self) -> None:
        _remove(*self._remove_files_args())

    def __enter__(self) -> Rosbag2Writer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None and self.discard_on_error:
            self.abort()
        else:
            self.close()


def _remove(files: list[Path], folder: Path | None) -> None:
    for p in files:
        try:
            p.unlink()
        except FileNotFoundError:
            pass
    if folder is not None:
        try:
            folder.rmdir()
        except OSError:
            pass  # something else was put into the folder: leave it


def _drop_unfinished(
    w: Backend, discard: bool, remove: tuple[list[Path], Path | None]
) -> None:
    w.discard()
    if discard:
        _remove(*remove)


def _as_bytes(topic: str, data: object) -> bytes:
    if isinstance(data, bytearray | memoryview):
        return bytes(data)
    raise BagError(
        f"topic {topic!r}: data must be serialized bytes, got {type(data).__name__} "
        "(use write_msg for message objects)"
    )
