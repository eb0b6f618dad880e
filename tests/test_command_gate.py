"""The plant's command acceptance without middleware: tags, stamps of the current sample,
stale/future/late counting (once per message, both motors), the warnings' keys."""

from __future__ import annotations

from epw_msgs_py.auth import CommandAuth, new_key
from epw_plant.commands import CommandGate
from epw_plant.drive import Counters

TS_NS = 1_000_000
TOPIC = "/drive/cmd"
V_D, V_Q = (1.0, -0.5), (2.0, 3.0)


def gate(auth: CommandAuth | None = None, realtime: bool = False) -> CommandGate:
    return CommandGate(Counters(), auth, TS_NS, TOPIC, realtime)


def tags(auth: CommandAuth, stamp: int, v_d=V_D, v_q=V_Q) -> tuple[float, float]:
    return (auth.tag(0, stamp, v_d[0], v_q[0]), auth.tag(1, stamp, v_d[1], v_q[1]))


def test_current_sample_accepted() -> None:
    g = gate()
    assert g.check(7, 7 * TS_NS, V_D, V_Q, (0.0, 0.0)) is None
    assert g.check(7, 7 * TS_NS, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)) is None
    assert vars(g.n) == vars(Counters())


def test_stale_and_future_in_lockstep() -> None:
    g = gate()
    key, text = g.check(7, 6 * TS_NS, V_D, V_Q, (0.0, 0.0))
    assert key == "stale" and TOPIC in text and "t=0.006000000 s" in text
    assert "t=0.007000000 s" in text
    key, text = g.check(7, 8 * TS_NS, V_D, V_Q, (0.0, 0.0))
    assert key == "future" and TOPIC in text
    key, _ = g.check(7, 7 * TS_NS + 1, V_D, V_Q, (0.0, 0.0))  # off by 1 ns: not this sample
    assert key == "future"
    # one message is one count, not one per motor
    assert (g.n.stale, g.n.future, g.n.late) == (1, 2, 0)


def test_late_in_real_time() -> None:
    g = gate(realtime=True)
    key, text = g.check(7, 5 * TS_NS, V_D, V_Q, (0.0, 0.0))
    assert key == "late" and "after its deadline (late commands: 1)" in text
    assert TOPIC in text and "t=0.005000 s" in text
    key, _ = g.check(7, 9 * TS_NS, V_D, V_Q, (0.0, 0.0))
    assert key == "future"
    key, text = g.check(8, 7 * TS_NS, V_D, V_Q, (0.0, 0.0))
    assert key == "late" and "(late commands: 2)" in text
    assert (g.n.stale, g.n.future, g.n.late) == (0, 1, 2)


def test_tags_verified_before_the_stamp() -> None:
    auth = CommandAuth(new_key())
    g = gate(auth)
    stamp = 3 * TS_NS
    good = tags(auth, stamp)
    assert g.check(3, stamp, V_D, V_Q, good) is None
    key, text = g.check(3, stamp, V_D, V_Q, good[::-1])  # the tags swapped between motors
    assert key == "auth" and "refused commands: 1" in text and TOPIC in text
    key, _ = g.check(3, stamp, V_D, V_Q, (0.0, 0.0))  # untagged
    assert key == "auth"
    # a forged command for a past sample counts as refused, not as stale
    key, _ = g.check(3, TS_NS, V_D, V_Q, (0.0, 0.0))
    assert key == "auth"
    assert (g.n.refused, g.n.stale) == (3, 0)
    # the right tags of another sample or other values do not verify
    assert g.check(3, stamp, V_D, V_Q, tags(auth, 2 * TS_NS))[0] == "auth"
    assert g.check(3, stamp, (1.0, -0.25), V_Q, good)[0] == "auth"
    assert g.n.refused == 5


def test_one_forged_motor_refuses_the_whole_message() -> None:
    auth = CommandAuth(new_key())
    g = gate(auth)
    stamp = 4 * TS_NS
    right, left = tags(auth, stamp)
    for forged in ((right, 12345.0), (12345.0, left), (right, 0.0)):
        key, text = g.check(4, stamp, V_D, V_Q, forged)
        assert key == "auth" and "not from the commander" in text
    assert g.n.refused == 3  # one per message
    # a changed value of one motor breaks that motor's tag only, and the message with it
    assert g.check(4, stamp, (V_D[0], 9.0), V_Q, (right, left))[0] == "auth"
    assert g.check(4, stamp, V_D, (V_Q[0], 9.0), (right, left))[0] == "auth"
    assert g.check(4, stamp, V_D, V_Q, (right, left)) is None
    assert g.n.refused == 5 and (g.n.stale, g.n.future) == (0, 0)


def test_malformed_counted() -> None:
    g = gate()
    key, text = g.malformed(ValueError("v_d: NaN"))
    assert key == "bad" and "(v_d: NaN)" in text and "malformed commands: 1" in text
    assert TOPIC in text
    assert g.malformed(ValueError("x"))[1].endswith("malformed commands: 2")
    assert g.n.malformed == 2
