"""Every file of the MCAP conformance suite (rebuilt byte for byte by tests/mcap_conformance.py):
``bag_tool.py info``, ``reindex`` and ``recover`` give the message count, topics, types and time
range the ``mcap`` library's streaming reader finds (the oracle: it reads every record in file
order and trusts no index)."""

from __future__ import annotations

import hashlib
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_conformance import build, variants, write_all

from epw_bag import tools as bag_tool

GOLDEN = Path(__file__).parent / "golden" / "mcap_conformance.sha256"
VARIANTS = list(variants())
NO_MESSAGES_START = 2**63 - 1


@dataclass
class Truth:
    count: int
    topics: dict[str, tuple[str, int]]  # topic -> (schema name or "", messages)
    start: int | None
    end: int | None
    attachments: list[tuple[str, str, int, int, bytes]]
    metadata: list[tuple[str, dict[str, str]]]
    channel_metadata: dict[str, dict[str, str]]


def stream_truth(path: Path) -> Truth:
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    channel_meta: dict[str, dict[str, str]] = {}
    counts: dict[int, int] = {}
    times: list[int] = []
    att: list[tuple[str, str, int, int, bytes]] = []
    meta: list[tuple[str, dict[str, str]]] = []
    with open(path, "rb") as f:
        for rec in StreamReader(f, validate_crcs=True).records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, rec.schema_id)
                channel_meta[rec.topic] = dict(rec.metadata)
            elif isinstance(rec, Message):
                times.append(rec.log_time)
                counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
            elif isinstance(rec, Attachment):
                att.append((rec.name, rec.media_type, rec.log_time, rec.create_time,
                            bytes(rec.data)))
            elif isinstance(rec, Metadata):
                meta.append((rec.name, dict(rec.metadata)))
    topics = {t: (schemas.get(s, "") if s else "", counts.get(c, 0))
              for c, (t, s) in channels.items()}
    return Truth(len(times), topics, min(times, default=None), max(times, default=None),
                 att, meta, channel_meta)


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = bag_tool.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def parse_info(out: str) -> tuple[int, dict[str, tuple[str, int]], int | None, int | None, int]:
    """(messages, topic -> (type, count), start ns, end ns, duration ns) of ``info``'s text."""
    count = int(re.search(r"^Messages: +(\d+)$", out, re.M).group(1))
    topics = {
        m["topic"]: ("" if m["type"] == "(no schema)" else m["type"], int(m["count"]))
        for m in re.finditer(r"Topic: (?P<topic>.*?) \| Type: (?P<type>.*?) \| "
                             r"Count: (?P<count>\d+) \|", out)
    }

    def stamp(key: str) -> int | None:
        m = re.search(rf"^{key}: .*\((\d+)\.(\d{{9}})\)$", out, re.M)
        return None if m is None else int(m.group(1)) * 10**9 + int(m.group(2))

    sec, nsec = re.search(r"^Duration: +(\d+)\.(\d{9})s$", out, re.M).groups()
    return count, topics, stamp("Start"), stamp("End"), int(sec) * 10**9 + int(nsec)


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return write_all(tmp_path_factory.mktemp("conformance"))


def test_the_generator_rebuilds_the_suite_byte_for_byte() -> None:
    """The oracle for the generator: the SHA-256 of each of foxglove/mcap's 416 files."""
    golden = {}
    for line in GOLDEN.read_text().splitlines():
        if line and not line.startswith("#"):
            sha, size, name = line.split()
            golden[name] = (sha, int(size))
    mine = {}
    for name, base, feats in VARIANTS:
        data = build(base, feats)
        mine[name] = (hashlib.sha256(data).hexdigest(), len(data))
    assert len(golden) == 416
    assert mine == golden


NAMES = [v[0] for v in VARIANTS]


@pytest.mark.parametrize("name", NAMES)
def test_info_agrees_with_the_streaming_reader(
    name: str, suite: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    path = suite[name]
    truth = stream_truth(path)
    code, out, err = run(capsys, "info", path)
    assert code == 0 and err == "", err
    count, topics, start, end, duration = parse_info(out)
    assert count == truth.count
    assert topics == truth.topics
    assert (start, end) == (truth.start, truth.end)
    assert duration == (truth.end - truth.start if truth.count else 0)
    assert "Warning:" not in out and "Note:" not in out, out


@pytest.mark.parametrize("name", NAMES)
def test_reindex_agrees_with_the_streaming_reader(
    name: str, suite: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    truth = stream_truth(suite[name])
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.copy(suite[name], bag / "bag_0.mcap")
    code, out, err = run(capsys, "reindex", bag)
    assert code == 0 and err == "", err
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == truth.count
    topics = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
              for t in info["topics_with_message_count"]}
    assert topics == truth.topics
    start = info["starting_time"]["nanoseconds_since_epoch"]
    duration = info["duration"]["nanoseconds"]
    if truth.count:
        assert (start, duration) == (truth.start, truth.end - truth.start)
    else:
        assert (start, duration) == (NO_MESSAGES_START, 0)
    code, out, _ = run(capsys, "info", bag)  # the rebuilt metadata agrees with the file
    assert code == 0 and "Note:" not in out and "Warning:" not in out, out


@pytest.mark.parametrize("name", NAMES)
def test_recover_agrees_with_the_streaming_reader(
    name: str, suite: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    truth = stream_truth(suite[name])
    out_bag = tmp_path / "rec"
    code, out, err = run(capsys, "recover", suite[name], "--out", out_bag)
    if not (truth.count or truth.attachments or truth.metadata):
        assert code == 2 and "nothing to recover" in err and not out_bag.exists(), (out, err)
        return
    assert code == 0 and err == "", err
    got = stream_truth(out_bag / "rec_0.mcap")
    assert got.count == truth.count
    assert got.topics == truth.topics
    assert (got.start, got.end) == (truth.start, truth.end)
    assert got.attachments == truth.attachments
    for topic, meta in truth.channel_metadata.items():  # kept, beside QoS and type hash
        assert got.channel_metadata[topic].items() >= meta.items()
    assert [m for m in got.metadata if m[0] != "rosbag2"] == truth.metadata
