"""Bag maintenance: ``ros2 bag info``-style summary, reindex, and crash recovery; the
``epw-bag`` command:

  epw-bag info BAG                   files, size, duration, start/end, counts per topic
  epw-bag reindex BAG                rebuild BAG/metadata.yaml from its .mcap files
  epw-bag recover SRC --out NEW_BAG  salvage every complete message of a bag or lone .mcap
                                     cut off by a crash into a new valid bag (with its
                                     attachments, metadata records and ros_distro)
  epw-bag merge OUT PART [PART ...]  merge per-node bag parts (epw_bag.merge;
                                     truncated ones too) into the new bag OUT; the parts
                                     are left as they are

Exit status: 0 on success, 2 on bad input (one message on stderr).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from epw_bag.errors import BagError
from epw_bag.mcap_backends import COMPRESSIONS
from epw_bag.mcap_reader import McapFile
from epw_bag.merge import copy_attachments, merge_parts
from epw_bag.opener import open_bag
from epw_bag.reader import Bag, natural_key, ros_distro_of, topics_from_mcaps
from epw_bag.reader import _parse_qos as parse_qos
from epw_bag.writer import METADATA_FILE, Rosbag2Writer, bag_metadata, write_metadata_file

__all__ = ["format_info", "reindex", "recover", "RecoverResult", "main"]


def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{int(value)} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{n} B"  # pragma: no cover


def _stamp(ns: int) -> str:
    sec, nsec = divmod(ns, 1_000_000_000)
    when = time.strftime("%b %e %Y %H:%M:%S", time.localtime(sec))
    return f"{when}.{nsec:09d} ({sec}.{nsec:09d})"


def format_info(bag: Bag) -> str:
    """The bag summary in ``ros2 bag info``'s layout (files, size, duration, start, end,
    message count, one line per topic), then any problems and notes."""
    pad = " " * 19
    files = [f.name if bag.path.is_dir() else str(f) for f in bag.files] or ["(none)"]
    lines = [
        "",
        "Files:             " + ("\n" + pad).join(files),
        f"Bag size:          {_size(bag.size)}",
        f"Storage id:        {bag.storage_identifier}",
        f"ROS Distro:        {bag.ros_distro or 'unknown'}",
    ]
    d_sec, d_nsec = divmod(bag.duration_ns, 1_000_000_000)
    lines.append(f"Duration:          {d_sec}.{d_nsec:09d}s")
    if bag.start_ns is not None and bag.end_ns is not None:
        lines.append(f"Start:             {_stamp(bag.start_ns)}")
        lines.append(f"End:               {_stamp(bag.end_ns)}")
    lines.append(f"Messages:          {bag.message_count}")
    topic_lines = [
        f"Topic: {t.name} | Type: {t.type or '(no schema)'} | Count: {t.message_count} | "
        f"Serialization Format: {t.serialization_format}"
        for t in bag.topics.values()
    ] or [""]
    lines.append("Topic information: " + ("\n" + pad).join(topic_lines))
    lines += [f"Warning: {p}" for p in bag.problems]
    lines += [f"Note: {n}" for n in bag.notes]
    return "\n".join(lines)


def reindex(bag_dir: str | os.PathLike[str]) -> Path:
    """Rebuild ``bag_dir/metadata.yaml`` (version 9) from the ``.mcap`` files in the folder;
    keeps ``custom_data`` and ``ros_distro`` of an existing metadata file, and its QoS and type
    hashes where the files' channels have none.  The files must be complete (use
    :func:`recover` for a truncated one)."""
    d = Path(bag_dir)
    if not d.is_dir():
        raise BagError(f"{d}: not a bag folder")
    files = sorted(d.glob("*.mcap"), key=natural_key)
    if not files:
        raise BagError(f"{d}: no .mcap files to index")
    old: dict[str, object] = {}
    meta_path = d / METADATA_FILE
    if meta_path.is_file():
        try:
            doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
            old = dict(doc.get("rosbag2_bagfile_information") or {})
        except (OSError, UnicodeDecodeError, yaml.YAMLError, AttributeError, TypeError):
            old = {}
    mcaps: list[McapFile] = []
    try:
        for f in files:
            try:
                mcaps.append(McapFile(f))
            except BagError as err:
                raise BagError(f"{err} -- salvage it with 'bag_tool.py recover'") from err
        topics = topics_from_mcaps(mcaps)
        kept = _old_topic_details(old)
        distro = str(old.get("ros_distro") or ros_distro_of(mcaps) or "")
        custom = old.get("custom_data")
        info = bag_metadata(
            files=[{
                "path": m.path.name, "message_count": m.info.message_count,
                "start": m.info.start_time, "end": m.info.end_time,
            } for m in mcaps],
            topics=[{
                "name": t.name, "type": t.type,
                "serialization_format": t.serialization_format,
                "offered_qos_profiles": [dict(q) for q in t.offered_qos_profiles]
                or kept.get(t.name, ([], ""))[0],
                "type_description_hash": t.type_description_hash
                or kept.get(t.name, ([], ""))[1],
                "message_count": t.message_count,
            } for t in topics.values()],
            custom_data={str(k): str(v) for k, v in custom.items()}
            if isinstance(custom, dict) else None,
            ros_distro=distro,
        )
    finally:
        for m in mcaps:
            m.close()
    try:
        return write_metadata_file(d, info)
    except OSError as err:
        raise BagError(f"{d}: cannot write {METADATA_FILE} ({err})") from err


def _old_topic_details(old: dict[str, Any]) -> dict[str, tuple[list[dict[str, Any]], str]]:
    """QoS (as rosbag2 Jazzy reads it) and type hash per topic of an old metadata.yaml, for
    the files' channels that lack them (e.g. a v4 bag: QoS only in metadata.yaml)."""
    out: dict[str, tuple[list[dict[str, Any]], str]] = {}
    for entry in old.get("topics_with_message_count") or []:
        try:
            tm = entry["topic_metadata"]
            qos = parse_qos(tm.get("offered_qos_profiles", ""), "metadata.yaml")
            out[str(tm["name"])] = ([dict(q) for q in qos],
                                    str(tm.get("type_description_hash", "") or ""))
        except (BagError, KeyError, TypeError, AttributeError):
            continue  # (a malformed entry: the files alone count)
    return out


@dataclass(frozen=True)
class RecoverResult:
    """Outcome of :func:`recover`."""

    out: Path
    messages: int
    topics: int
    problems: tuple[str, ...]
    attachments: int = 0
    metadata: int = 0
    """Metadata records copied (the ``rosbag2`` record is written anew, not counted)."""


def recover(
    source: str | os.PathLike[str], out: str | os.PathLike[str], *, compression: str = "zstd"
) -> RecoverResult:
    """Copy every complete message of ``source`` (a bag folder or a lone ``.mcap``, possibly
    cut off by a crash: no footer, no summary, a partial last chunk) into the new valid bag
    ``out``, keeping topics (any schema or encoding, schemaless too, channel metadata),
    stored definitions,
    QoS (as rosbag2 Jazzy reads it), type hashes, both timestamps, attachments, metadata
    records, ``custom_data`` and the source's ``ros_distro``.  BagError (and no ``out``) when
    nothing at all could be kept."""
    src = Path(source)
    dst = Path(out)
    if dst.exists():
        raise BagError(f"{dst}: already exists (choose a new --out folder)")
    with open_bag(src, tolerant=True) as bag:
        # (a sqlite3 bag has no _mcaps: its rows are copied, the definitions regenerated)
        if not bag._mcaps and not bag.topics:
            raise BagError(
                f"{src}: nothing readable to recover ({'; '.join(bag.problems) or 'no files'})"
            )
        schemas = {s.name: (s.encoding, s.data) for m in reversed(bag._mcaps)
                   for s in m.info.schemas.values()}  # (the first file's wins)
        channel_meta = {c.topic: c.metadata for m in reversed(bag._mcaps)
                        for c in m.info.channels.values()}
        problems = list(bag.problems)
        n = n_att = n_meta = 0
        with Rosbag2Writer(dst, compression=compression, discard_on_error=True,
                           custom_data=_custom_data(bag), ros_distro=bag.ros_distro,
                           backend="mcap") as w:  # (publish times, empty topics kept)
            for t in bag.topics.values():
                try:
                    w.add_topic(
                        t.name, t.type, [dict(q) for q in t.offered_qos_profiles],
                        serialization_format=t.serialization_format,
                        definition=schemas.get(t.type, ("", b"") if not t.type else None),
                        type_hash=t.type_description_hash,
                        channel_metadata=channel_meta.get(t.name),
                    )
                except BagError as err:
                    problems.append(f"skipped topic {t.name!r}: {err}")
            kept = set(w.topics)
            for topic, lt, pt, data in bag.records():
                if topic in kept:
                    w.write(topic, data, lt, pt, strict=False)  # (as it was, whatever it is)
                    n += 1
            n_att += copy_attachments(bag, w, problems)
            for name, meta in bag.metadata_records():
                if name != "rosbag2":  # (the writer writes the new bag's own)
                    w.write_metadata(name, meta)
                    n_meta += 1
            if not (n or n_att or n_meta):  # (raised inside the writer's block: no bag left)
                raise BagError(
                    f"{src}: nothing to recover (no complete message to salvage, no "
                    "attachment, no metadata record)"
                    + (f" ({'; '.join(problems)})" if problems else ""))
        return RecoverResult(dst, n, len(kept), tuple(problems), n_att, n_meta)


def _custom_data(bag: Bag) -> dict[str, str] | None:
    custom = (bag.metadata or {}).get("custom_data")
    if isinstance(custom, dict):
        return {str(k): str(v) for k, v in custom.items()}
    return None


def _info(args: argparse.Namespace) -> int:
    with open_bag(args.bag, tolerant=args.tolerant) as bag:
        print(format_info(bag))
    return 0


def _reindex(args: argparse.Namespace) -> int:
    path = reindex(args.bag)
    with open_bag(args.bag) as bag:
        print(f"wrote {path}: {bag.message_count} messages on {len(bag.topics)} topics "
              f"in {len(bag.files)} file(s)")
    return 0


def _recover(args: argparse.Namespace) -> int:
    result = recover(args.source, args.out)
    for problem in result.problems:
        print(f"note: {problem}")
    extra = "".join(f", {k} {what}" for k, what in (
        (result.attachments, "attachment(s)"), (result.metadata, "metadata record(s)")) if k)
    print(f"recovered {result.messages} messages on {result.topics} topics{extra} "
          f"into {result.out}")
    return 0


def _merge(args: argparse.Namespace) -> int:
    print(merge_parts(args.parts, args.out, compression=args.compression).summary())
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(prog="epw-bag", description=(__doc__ or "").split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="summarize a bag like `ros2 bag info`")
    p.add_argument("bag", help="bag folder or .mcap file")
    p.add_argument("--tolerant", action="store_true",
                   help="report what is readable of a truncated or damaged bag")
    p.set_defaults(func=_info)
    p = sub.add_parser("reindex", help="rebuild metadata.yaml from the bag's .mcap files")
    p.add_argument("bag", help="bag folder")
    p.set_defaults(func=_reindex)
    p = sub.add_parser("recover", help="salvage a crashed bag or .mcap into a new bag")
    p.add_argument("source", help="bag folder or .mcap file (may be truncated)")
    p.add_argument("--out", required=True, help="new bag folder to create")
    p.set_defaults(func=_recover)
    p = sub.add_parser("merge", help="merge per-node bag parts into one new bag")
    p.add_argument("out", help="new bag folder to create (or an empty one)")
    p.add_argument("parts", nargs="+", metavar="PART",
                   help="part folders in merge order (messages of equal log times follow it)")
    p.add_argument("--compression", choices=COMPRESSIONS, default="zstd",
                   help="chunk compression of the merged bag (default: zstd)")
    p.set_defaults(func=_merge)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except BagError as err:
        print(f"bag_tool.py {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
