"""The MCAP file writers behind :class:`~epw_bag.writer.Rosbag2Writer`.

Two interchangeable backends with one small interface (schemas, channels, messages,
metadata and attachment records; the caller counts messages and times):

- ``foxglove`` (default): foxglove-sdk's ``MCAPWriter`` (Rust, mcap-rust).  It writes the
  publish time equal to the log time (``Channel.log`` takes a log time only), a channel
  record only once the channel has a message, no channel without a schema (its ``Channel``
  allows that for JSON only), and its header's ``library`` is its own
  (``foxglove-sdk-python/<version> mcap-rust/<version>``).  Everything else rosbag2 writes
  it writes the same (tests/test_writer_backends.py compares them).
- ``mcap``: the ``mcap`` package's Python writer: every field settable (publish times,
  channels without messages or without a schema, the header's library); 3 to 5 times
  slower a message.

``benchmarks/bench_bag_writer.py`` measures them side by side (``docs/benchmarks.md``).  Both
write finished chunks to the file as they go, so a crash loses at most the open chunk.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from epw_bag.errors import BagError

__all__ = ["BACKENDS", "COMPRESSIONS", "Backend", "Put", "open_backend"]

BACKENDS = ("foxglove", "mcap")
COMPRESSIONS = ("zstd", "lz4", "none")
ZSTD_LEVEL = 1  # rosbag2's "fastwrite"-like choice: the recorder must keep up
Put = Callable[..., None]
"""Write one message: ``(sequence, log_time_ns, publish_time_ns, data)``, or ``(data,
log_time_ns)`` for a backend with ``log_only`` (it numbers the sequences 1, 2, ... itself)."""


class Backend(Protocol):
    """What :class:`Rosbag2Writer` needs of an MCAP writer."""

    keeps_publish_time: bool
    writes_empty_channels: bool
    log_only: bool

    def add_schema(self, name: str, encoding: str, data: bytes) -> int: ...
    def add_channel(self, topic: str, encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> Put: ...
    def add_metadata(self, name: str, data: dict[str, str]) -> None: ...
    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int,
                       create_time: int) -> None: ...
    def close(self) -> None: ...
    def discard(self) -> None: ...


class FoxgloveBackend:
    """foxglove-sdk's MCAP writer, in a :class:`foxglove.Context` of its own (so channels of
    other writers or a Foxglove server in the process do not reach this file)."""

    keeps_publish_time = False
    writes_empty_channels = False
    log_only = True

    def __init__(self, path: Path, *, profile: str, compression: str, chunk_size: int) -> None:
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self._fg = foxglove
        comp = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}
        self._ctx = foxglove.Context()
        opts = MCAPWriteOptions(
            profile=profile, compression=comp[compression], chunk_size=chunk_size,
            compression_level=ZSTD_LEVEL if compression == "zstd" else 0,
            compression_threads=0,  # compress in the caller's thread: CPU time is the cost
        )
        self._w: Any = foxglove.open_mcap(path, context=self._ctx, writer_options=opts)
        self._schemas: list[Any] = []
        self._channels: list[Any] = []
        self.closed = False

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._schemas.append(self._fg.Schema(name=name, encoding=encoding, data=data))
        return len(self._schemas)

    def add_channel(self, topic: str, encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> Put:
        if not schema_id:  # (Channel takes no schema only with JSON messages)
            raise BagError(f"topic {topic!r}: the 'foxglove' writer cannot write a channel "
                           "without a schema (use backend='mcap')")
        ch = self._fg.Channel(topic, schema=self._schemas[schema_id - 1],
                              message_encoding=encoding, context=self._ctx, metadata=metadata)
        self._channels.append(ch)
        return ch.base.log  # the Rust method itself (Channel.log adds a Python call)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.write_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int,
                       create_time: int) -> None:
        self._w.attach(log_time=log_time, create_time=create_time, name=name,
                       media_type=media_type, data=data)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._w.close()
        registry = getattr(self._fg.channel, "_channels_by_id", {})  # foxglove keeps every
        for ch in self._channels:  # Channel alive in a module-level dict: let them go
            ch.close()
            registry.pop(ch.id(), None)

    def discard(self) -> None:
        self.close()  # (the caller deletes the file)


class McapPackageBackend:
    """The ``mcap`` package's writer (pure Python)."""

    keeps_publish_time = True
    writes_empty_channels = True
    log_only = False

    def __init__(self, path: Path, *, profile: str, library: str, compression: str,
                 chunk_size: int) -> None:
        from mcap.writer import CompressionType, Writer

        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
        self._f = open(path, "xb", buffering=1 << 20)
        self._w = Writer(self._f, chunk_size=chunk_size, compression=comp[compression])
        self._w.start(profile=profile, library=library)
        self.closed = False

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        return int(self._w.register_schema(name=name, encoding=encoding, data=data))

    def add_channel(self, topic: str, encoding: str, schema_id: int,
                    metadata: dict[str, str]) -> Put:
        cid = self._w.register_channel(topic=topic, message_encoding=encoding,
                                       schema_id=schema_id, metadata=metadata)
        add = self._w.add_message

        def put(seq: int, log_time: int, publish_time: int, data: bytes) -> None:
            add(cid, log_time, data, publish_time, seq)
        return put

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.add_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int,
                       create_time: int) -> None:
        self._w.add_attachment(create_time=create_time, log_time=log_time, name=name,
                               media_type=media_type, data=data)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._w.finish()
            self._f.close()

    def discard(self) -> None:
        if not self.closed:
            self.closed = True
            self._f.close()


def default_backend() -> str:
    """``$EPW_BAG_WRITER`` if set (a benchmark or a fallback switch), else ``foxglove``."""
    name = os.environ.get("EPW_BAG_WRITER", "") or "foxglove"
    if name not in BACKENDS:
        raise BagError(f"EPW_BAG_WRITER={name!r}: must be one of {', '.join(BACKENDS)}")
    return name


def open_backend(name: str, path: Path, *, profile: str, library: str, compression: str,
                 chunk_size: int) -> Backend:
    """A new MCAP file ``path`` (must not exist) written by backend ``name``."""
    if name == "foxglove":
        if path.exists():  # (open_mcap refuses too, with a less clear message)
            raise FileExistsError(f"{path}: already exists")
        return FoxgloveBackend(path, profile=profile, compression=compression,
                               chunk_size=chunk_size)
    if name == "mcap":
        return McapPackageBackend(path, profile=profile, library=library,
                                  compression=compression, chunk_size=chunk_size)
    raise BagError(f"writer backend {name!r}: must be one of {', '.join(BACKENDS)}")
