"""A test node that paces the lockstep plant as a recorder does: subscribed to every topic
of the plant (with ``wait_for_subscribers 1`` the plant waits for it before sample 0) and
acknowledging the newest sample it has seen on the recorder's progress topic (with
``recorder_window`` the plant stays at most that many samples ahead of it).  Inputs the
test sends then land at their simulated time however slowly the test process runs."""

from __future__ import annotations

from typing import Any

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py.auth import CommandAuth
from epw_sil.faults.probe import PLANT_TOPICS

PACE = 100  # samples the plant may run ahead of the test node (its recorder_window)
PLANT_PARAMS = {"wait_for_subscribers": 1, "recorder_window": PACE}
"""Plant parameters of a run paced by a :class:`PlantPacer`."""


class PlantPacer:
    """Subscribes ``node`` to every plant topic but ``own`` (those the test subscribes to
    itself); :meth:`ack` acknowledges a sample stamp (ns), signed with ``auth``."""

    def __init__(self, node: Any, own: set[str], auth: CommandAuth | None) -> None:
        for topic in set(PLANT_TOPICS) - own:
            spec = c.topic(topic)
            node.create_subscription(spec.msg_class, topic, lambda _d: None, spec.qos,
                                     raw=True)
        spec = c.topic(c.RECORDER_PROGRESS)
        self._pub = node.create_publisher(spec.msg_class, spec.name, spec.qos)
        self._auth = auth
        self.acked = -1

    def ack(self, stamp_ns: int) -> None:
        """Acknowledge every sample up to ``stamp_ns`` (only a newer one: a signed progress
        is taken only if newer than the last)."""
        if stamp_ns > self.acked:
            self._pub.publish(codec.progress(stamp_ns, self._auth))
            self.acked = stamp_ns
