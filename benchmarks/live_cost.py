"""The cost of ``epw-sil --live`` on the lockstep SIL (``benchmarks/bench_sil.py --live``).

Per repetition, side by side and in alternating order (A B C, then C B A ...): the recorded
lockstep run without the bridge (``off``), with the bridge and nobody watching (``idle``),
with the dashboard's feed read over SSE (``page``), and with it watched by both
(``watched``: the feed and a Foxglove client subscribed to every channel at the full 1 kHz,
both in this process, so the client's own CPU time is on this 2-core machine too).  In every
variant the plant starts once the other nodes are up (and, when watched, the bridge watches
what its watchers asked for).  Reports steps/s
(the plant's own timing), the medians' ratios to ``off``, the frames and messages the
watchers got, and whether each bag holds the same messages as the first ``off`` run: per
contract topic, the same payloads byte for byte (lockstep is deterministic; log times may
differ; a command's tags are keyed per run and left out).

Recording is the SIL's default (``SilConfig.recorder = "parts"``): each node writes its bag
part in-process and the launcher merges them, so no recorder process shares the CPUs with the
bridge, and the views (wheel states, currents, voltages ...: ``epw_nodekit.views``)
go out on the graph only while a watcher subscribes to them.  ``live_cost(recorder="node")``
runs the recorder process instead (every view then has a reader and is published in every
variant).
"""

from __future__ import annotations

import hashlib
import json
import re
import statistics
import struct
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import _bench_setup  # noqa: F401  (first: the project's venv and this checkout)

from epw_sil.launcher import SilConfig, SilRun, failure_text, next_domain, sil_env

VARIANTS = ("off", "idle", "page", "watched")
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def bag_digest(bag: Path) -> dict[str, tuple[int, str]]:
    """Per contract topic: (message count, SHA-256 of its payloads sorted).  A command's tags
    (``effort``) are left out: they are keyed with each run's own command key."""
    from epw_bag.opener import open_bag
    from epw_msgs_py import codec
    from epw_msgs_py import contract as c

    per: dict[str, list[bytes]] = {}
    with open_bag(bag) as b:
        for topic, _, data in b.messages(sorted(set(c.TOPICS) & set(b.topics))):
            if topic in c.COMMAND_TOPICS:
                stamp, v_d, v_q, _tags = codec.decode_drive_command(data)
                data = struct.pack("<q4d", stamp, *v_d, *v_q)
            per.setdefault(topic, []).append(bytes(data))
    out = {}
    for topic, items in sorted(per.items()):
        h = hashlib.sha256()
        for d in sorted(items):
            h.update(len(d).to_bytes(4, "little") + d)
        out[topic] = (len(items), h.hexdigest())
    return out


class Watchers:
    """A dashboard feed (SSE frames counted) and a Foxglove client subscribed to every
    channel (messages counted), each in a thread."""

    def __init__(self, http_url: str, ws_url: str | None) -> None:
        self.frames = 0
        self.messages = 0
        self.channels = 0
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._sse, args=(http_url,), daemon=True)]
        if ws_url is not None:  # (None: the page alone)
            self.threads.append(threading.Thread(target=self._fox, args=(ws_url,), daemon=True))
        for t in self.threads:
            t.start()

    def _sse(self, url: str) -> None:
        with urllib.request.urlopen(url + "events", timeout=30) as r:
            for line in r:
                if line.startswith(b"data: "):
                    self.frames += 1
                if self.stop.is_set():
                    return

    def _fox(self, url: str) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        with connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
            subscribed = False
            while not self.stop.is_set():
                try:
                    msg = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                except ConnectionClosed:  # the bridge ended with the run
                    return
                if isinstance(msg, bytes):  # (a message: opcode 1)
                    self.messages += 1
                    continue
                doc = json.loads(msg)
                if doc.get("op") == "advertise" and not subscribed:
                    subs = [{"id": i, "channelId": ch["id"]}
                            for i, ch in enumerate(doc["channels"])]
                    self.channels = len(subs)
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    subscribed = True

    def close(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5)


def _wait_log(run: SilRun, pattern: str, node: str = "live",
              timeout: float = 120.0) -> re.Match[str]:
    deadline = time.monotonic() + timeout
    while True:
        m = re.search(pattern, run.log(node))
        if m:
            return m
        if time.monotonic() > deadline:
            raise SystemExit(f"bench_sil: no {pattern!r} in the {node}'s log: "
                             f"{run.log(node)[-800:]}")
        time.sleep(0.05)


def one_run(variant: str, scenario: Path | None, work: Path,
            recorder: str = "parts") -> dict[str, Any]:
    from epw_live.bridge import served

    logs = work / "logs"
    cfg = SilConfig(scenario=scenario, bag=work / "bag", live=variant != "off",
                    live_args=["--port", "0", "--http-port", "0"], recorder=recorder)
    watchers = None
    with SilRun(cfg, logs, sil_env(logs, next_domain()), start_plant=False) as run:
        try:
            # the same start for every variant: the plant once the others are up (its timing
            # runs from sample 0, which waits for the graph)
            _wait_log(run, r"\[epw_controller\]: ", "controller")
            if recorder == "node":
                _wait_log(run, r"recording \d+ topics", "recorder")
            _wait_log(run, r"\[epw_trajectory\]: mode", "trajectory")
            if variant != "off":
                _wait_log(run, r"live: serving")
            if variant in ("page", "watched"):
                ws = _wait_log(run, r"foxglove (ws://\S+)").group(1)
                http = _wait_log(run, r"dashboard (http://\S+)").group(1)
                watchers = Watchers(http, ws if variant == "watched" else None)
                _wait_log(run, rf"watching {len(served())} topics" if variant == "watched"
                          else r"watching [1-9]\d* topics")
            run.start_plant()
            codes = run.wait(timeout=600)
        finally:
            if watchers is not None:
                watchers.close()
        if any(codes.values()):
            why = "; ".join(failure_text(n, code, line) for n, code, line in run.failures())
            return {"variant": variant, "failed": f"{codes}: {why or 'see the logs'}",
                    "logs": str(logs)}
        t = run.timing()
    out: dict[str, Any] = {"variant": variant, "steps_per_s": t["steps_per_s"],
                           "steps": t["steps"], "digest": bag_digest(work / "bag")}
    if watchers is not None:
        out.update(frames=watchers.frames, foxglove_messages=watchers.messages,
                   channels=watchers.channels)
    return out


def live_cost(scenario: Path | None, repeat: int, json_path: Path | None,
               recorder: str = "parts") -> int:
    """Run the variants; print and (``json_path``) write the figures.  0 if every bag equals
    the one without the bridge, 1 if one differs, 3 if runs failed (their logs are kept).
    ``recorder``: ``SilConfig.recorder`` of every run."""
    import shutil
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix="epw_bench_live_"))
    runs: list[dict[str, Any]] = []
    for i in range(repeat):
        order = VARIANTS if i % 2 == 0 else tuple(reversed(VARIANTS))
        for v in order:
            r = one_run(v, scenario, tmp / f"{v}{i}", recorder)
            runs.append(r)
            if "failed" in r:
                print(f"run {i + 1} {v:8s}: FAILED {r['failed']} (logs {r['logs']})", flush=True)
                continue
            extra = (f", page {r['frames']} frames, Foxglove {r['foxglove_messages']} "
                     f"messages on {r['channels']} channels" if v == "watched" else
                     f", page {r['frames']} frames" if v == "page" else "")
            print(f"run {i + 1} {v:8s}: {r['steps_per_s']:6.0f} steps/s{extra}", flush=True)
    ok = [r for r in runs if "failed" not in r]
    failed = len(runs) - len(ok)
    if not any(r["variant"] == "off" for r in ok) or {r["variant"] for r in ok} != set(VARIANTS):
        print(f"bench_sil: too many failed runs to compare ({failed}); logs in {tmp}")
        return 3
    ref = next(r["digest"] for r in ok if r["variant"] == "off")
    med = {v: statistics.median(r["steps_per_s"] for r in ok if r["variant"] == v)
           for v in VARIANTS}
    same = {v: all(r["digest"] == ref for r in ok if r["variant"] == v) for v in VARIANTS}
    res = {"repeat": repeat, "recorder": recorder, "failed_runs": failed,
           "steps_per_s_median": med,
           "ratio_to_off": {v: med[v] / med["off"] for v in VARIANTS},
           "bags_equal_to_off": same,
           "runs": [{k: v for k, v in r.items() if k != "digest"} for r in runs],
           "messages_compared": sum(n for n, _ in ref.values())}
    print(f"medians of {repeat} interleaved runs (lockstep, recording: {recorder})"
          + (f", {failed} failed run(s) left out" if failed else "") + ":")
    for v in VARIANTS:
        n = sum(r["variant"] == v for r in ok)
        print(f"  {v:8s}: {med[v]:6.0f} steps/s, ratio to off {med[v] / med['off']:.3f}, "
              f"bags {'identical' if same[v] else 'DIFFERENT'} ({n} runs)")
    print(f"  (bags compared per contract topic, {res['messages_compared']} messages each)")
    for r in ok:
        diff = {t: (ref.get(t, (0, ""))[0], r["digest"].get(t, (0, ""))[0])
                for t in sorted(set(ref) | set(r["digest"]))
                if ref.get(t) != r["digest"].get(t)}
        if diff:
            print(f"  {r['variant']}: differs on {diff} (messages: off, this run)")
    if json_path:
        json_path.write_text(json.dumps(res, indent=2) + "\n")
    if failed:
        print(f"  logs of the failed runs kept in {tmp}")
        return 3
    shutil.rmtree(tmp, ignore_errors=True)
    return 0 if all(same.values()) else 1
