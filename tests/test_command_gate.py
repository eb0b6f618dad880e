"""The plant's command acceptance without middleware: tags, stamps of the current sample,
stale/future/late counting, the warnings' keys."""

from __future__ import annotations

from epw_msgs_py.auth import CommandAuth, new_key
from epw_plant.commands import CommandGate
from epw_plant.drive import Counters

TS_NS = 1_000_000
TOPICS = ("/right/cmd", "/left/cmd")


def gate(auth: CommandAuth | None = None, realtime: bool = False) -> CommandGate:
    return CommandGate(Counters(), auth, TS_NS, TOPICS, realtime)


def test_current_sample_accepted() -> None:
    g = gate()
    assert g.check(0, 7, 7 * TS_NS, 1.0, 2.0, 0.0) is None
    assert g.check(1, 7, 7 * TS_NS, 1.0, 2.0, 0.0) is None
    assert vars(g.n) == vars(Counters())


def test_stale_and_future_in_lockstep() -> None:
    g = gate()
    key, text = g.check(0, 7, 6 * TS_NS, 0.0, 0.0, 0.0)
    assert key == "stale0" and "/right/cmd" in text and "t=0.006000000 s" in text
    assert "t=0.007000000 s" in text
    key, text = g.check(1, 7, 8 * TS_NS, 0.0, 0.0, 0.0)
    assert key == "future1" and "/left/cmd" in text
    key, _ = g.check(1, 7, 7 * TS_NS + 1, 0.0, 0.0, 0.0)  # off by 1 ns: not this sample
    assert key == "future1"
    assert (g.n.stale, g.n.future, g.n.late) == (1, 2, 0)


def test_late_in_real_time() -> None:
    g = gate(realtime=True)
    key, text = g.check(0, 7, 5 * TS_NS, 0.0, 0.0, 0.0)
    assert key == "late0" and "after its deadline (late commands: 1)" in text
    key, _ = g.check(0, 7, 9 * TS_NS, 0.0, 0.0, 0.0)
    assert key == "future0"
    assert (g.n.stale, g.n.future, g.n.late) == (0, 1, 1)


def test_tags_verified_before_the_stamp() -> None:
    auth = CommandAuth(new_key())
    g = gate(auth)
    stamp = 3 * TS_NS
    assert g.check(1, 3, stamp, 1.5, -2.0, auth.tag(1, stamp, 1.5, -2.0)) is None
    key, text = g.check(1, 3, stamp, 1.5, -2.0, auth.tag(0, stamp, 1.5, -2.0))  # other side
    assert key == "auth1" and "refused commands: 1" in text
    key, _ = g.check(0, 3, stamp, 1.5, -2.0, 0.0)  # untagged
    assert key == "auth0"
    # a forged command for a past sample counts as refused, not as stale
    key, _ = g.check(0, 3, TS_NS, 1.5, -2.0, 0.0)
    assert key == "auth0"
    assert (g.n.refused, g.n.stale) == (3, 0)


def test_malformed_counted() -> None:
    g = gate()
    key, text = g.malformed(1, ValueError("v_d: NaN"))
    assert key == "bad1" and "(v_d: NaN)" in text and "malformed commands: 1" in text
    assert g.malformed(1, ValueError("x"))[1].endswith("malformed commands: 2")
    assert g.n.malformed == 2
