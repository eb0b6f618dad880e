"""The dashboard as a person uses it, in headless Chromium on a real-time SIL with --live:
the values move, the steering slider turns the reference left (right wheel ahead), the stop
button puts the drive in its safe state; screenshots kept under tmp_path."""

from __future__ import annotations

import re
import time

import pytest
from cdp import Browser, find_browser

from epw_msgs_py import contract as c
from epw_sil.launcher import SilConfig, SilRun, next_domain, ros_context, sil_env

pytest.importorskip("websockets.sync.client", reason="needs websockets (test extra)")
BROWSER = find_browser()
pytestmark = pytest.mark.skipif(
    BROWSER is None, reason="no Chromium on PATH (.ci/run installs Debian's chromium)")
SAFE = ("safe_stop", "held")


def poll(what, pred, timeout, logs=None):
    deadline = time.monotonic() + timeout
    while True:
        got = pred()
        if got:
            return got
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} within {timeout} s" + (f"\n{logs()}" if logs else ""))
        time.sleep(0.1)


def publishers(domain, topic):
    """Who publishes ``topic`` on ``domain`` (for a failure message: two graphs on one
    domain mix their samples)."""
    import rclpy
    from rclpy.node import Node

    ctx = ros_context(domain)
    node = Node("dashboard_test_probe", context=ctx)
    try:
        time.sleep(1.0)  # (discovery, for a diagnostic only)
        return [(i.node_namespace, i.node_name) for i in
                node.get_publishers_info_by_topic(topic)]
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def test_dashboard_shows_steers_and_stops_a_live_run(tmp_path):
    scenario = tmp_path / "straight.yaml"
    # long enough to watch (stopped early by the test); no scripted steering
    scenario.write_text("duration: 30.0\nsteering:\n  points_deg: [[0.0, 0.0]]\n")
    logs = tmp_path / "logs"
    # the watchdog at 10 s: on a loaded VM commands come late (README, The ROS 2 graph), and the
    # safe state must come from the page's button, not from the load
    cfg = SilConfig(scenario=scenario, record=False, realtime=True, rtf=0.5, pin=False,
                    live=True, live_args=["--port", "0", "--http-port", "0", "--no-foxglove"],
                    params={"plant": {"command_timeout": 10.0}})
    domain = next_domain()
    with SilRun(cfg, logs, sil_env(logs, domain)) as sil:
        def tail():
            return "\n".join(f"--- {n}.log\n{sil.log(n)[-1500:]}" for n in sil.procs)

        m = poll("dashboard", lambda: re.search(r"dashboard (http://\S+)", sil.log("live")),
                 30, tail)
        with Browser(BROWSER, m.group(1), tmp_path / "profile") as b:
            def tail():  # noqa: F811 (the logs and what the page has)
                frame = b.js("JSON.stringify(window.epwLive && epwLive.last)")
                return "\n".join([f"--- page's last frame\n{frame}"] + [
                    f"--- {n}.log\n{sil.log(n)[-1500:]}" for n in sil.procs])

            # the page is live once frames with wheel states arrive
            poll("frames", lambda: b.js("window.epwLive && epwLive.last && "
                                        "epwLive.last.pos !== null"), 30, tail)
            poll("moving chair", lambda: (number(b.js("epwLive.last.v")) or 0) > 0.05, 20, tail)
            before = b.js("[document.getElementById('t').textContent, "
                          "document.getElementById('pos-r').textContent, epwLive.frames]")
            time.sleep(2.0)  # the "over two seconds": what a person would watch
            after = b.js("[document.getElementById('t').textContent, "
                         "document.getElementById('pos-r').textContent, epwLive.frames]")
            assert number(after[0]) > number(before[0]), (before, after)  # sim time
            assert after[1] != before[1], (before, after)  # the right wheel turned
            assert after[2] - before[2] >= 20, (before, after)  # ~30 frames/s (>= 10 /s)

            def refs():
                return [number(b.js(f"document.getElementById('{i}').textContent"))
                        for i in ("ref-vel-r", "ref-vel-l")]
            r, l = refs()
            # straight: the right wheel's reference is not ahead (a steering from elsewhere on
            # this domain would show here: ROS domains of parallel runs can collide)
            assert r is not None and r - l < 0.05, (r, l, b.js("epwLive.last.delta"),
                                                     publishers(domain, c.WHEEL_REFERENCE))
            # the slider by keyboard, as a person would: 30 steps of 0.01 rad to the left
            b.js("document.getElementById('steer').focus()")
            for _ in range(30):
                b.key("ArrowRight")
            assert b.js("document.getElementById('steer').value") == "0.3"
            # δ > 0 turns left: the right wheel is outer, its reference pulls ahead
            poll("right wheel's reference ahead", lambda: (lambda rl: rl[0] is not None and
                 rl[0] > rl[1] + 0.2)(refs()), 15, tail)
            poll("shaped steering on the page",
                 lambda: (b.js("epwLive.last.delta && epwLive.last.delta[1]") or 0) > 0.1, 15)
            shot = b.screenshot(tmp_path / "dashboard_steering.png")
            print(f"screenshot: {shot}")
            assert b.js("document.getElementById('drive-state').textContent") == "running"
            b.click("#stop")
            state = poll("safe state on the page", lambda: (lambda s: s if s in SAFE else None)(
                b.js("document.getElementById('drive-state').textContent")), 15, tail)
            stop = poll("stop answer", lambda: b.js("epwLive.last.stop && "
                                                    "epwLive.last.stop.state === 'answered' "
                                                    "&& epwLive.last.stop"), 10, tail)
            assert stop["success"] is True and "active short circuit" in stop["message"], stop
            shot = b.screenshot(tmp_path / "dashboard_stopped.png")
            print(f"screenshot: {shot} (drive {state})")
        assert "safe stop requested from the page" in sil.log("live")
        assert "operator stop (service)" in sil.log("plant")
