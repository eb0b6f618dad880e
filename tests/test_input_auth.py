"""The inputs' tags (epw_msgs_py.auth): the plant's drive state and the reference node's
reference verify under the run's key only, as sent; the documented few lines agree."""

from __future__ import annotations

import hashlib
import importlib.util
import struct

import pytest

from epw_msgs_py import codec
from epw_msgs_py import contract as c
from epw_msgs_py import convert as cv
from epw_msgs_py.auth import AuthError, CommandAuth
from epw_msgs_py.errors import ContractError
from epw_sil.launcher import ROOT

KEY = "0123456789abcdef" * 2
AUTH = CommandAuth(KEY)
OTHER = CommandAuth("f" * 32)
TS = 1_000_000
REF = (((1.0, 2.0), (3.0, 4.0), (5.0, 6.0)), ((1.5, 2.5), (3.5, 4.5), (5.5, 6.5)))


def _state(stamp: int = 7 * TS, auth: CommandAuth | None = AUTH, speed: float = 3.0) -> bytes:
    return codec.drive_state(stamp, (1.0, 2.0), (speed, 4.0), (0.5, 0.25), (7.0, 8.0),
                             (0.1, 0.2), auth)


def _reference(stamp: int = 7 * TS, auth: CommandAuth | None = AUTH) -> bytes:
    return codec.reference_payloads(*REF, stamp, TS, 0.0, 0.0, 0.0, auth)[0]


def test_a_tagged_state_verifies_under_its_key_only():
    want = (7 * TS, (1.0, 2.0), (3.0, 4.0), (0.5, 0.25), (7.0, 8.0))
    assert codec.decode_drive_state(_state()) == want  # (no key: not looked at)
    assert codec.decode_drive_state(_state(), AUTH) == want
    for data, auth in ((_state(), OTHER), (_state(auth=None), AUTH), (_state(auth=OTHER), AUTH)):
        with pytest.raises(AuthError, match=r"effort\[2\] \(tag\).*forged, or from another run"):
            codec.decode_drive_state(data, auth)
    assert issubclass(AuthError, ContractError)  # (a node never dies of it)


def test_a_changed_value_or_stamp_does_not_verify():
    good = _state()  # (the plant's tag: bytes -16..-8)
    forged = _state(speed=3.5)[:-16] + good[-16:]  # another speed, the genuine tag
    with pytest.raises(AuthError):
        codec.decode_drive_state(forged, AUTH)
    later = _state(stamp=8 * TS)[:-16] + good[-16:]  # replayed into another sample
    with pytest.raises(AuthError):
        codec.decode_drive_state(later, AUTH)
    ref_later = _reference(stamp=8 * TS, auth=None)
    with pytest.raises(AuthError, match=r"points\[0\]\.effort \(tag\)"):
        codec.decode_wheel_reference(ref_later, TS, AUTH)


def test_a_forgery_with_a_nan_counts_as_forged_a_genuine_nan_as_bad():
    """The tag is checked before the values: a forger's NaN is a forgery (the controller's
    ``refused_forged``), only the sender's own NaN is a bad message."""
    nan = float("nan")
    with pytest.raises(AuthError):
        codec.decode_drive_state(_state(speed=nan, auth=None), AUTH)
    with pytest.raises(ContractError, match="finite") as err:
        codec.decode_drive_state(_state(speed=nan), AUTH)
    assert not isinstance(err.value, AuthError)
    bad = (((nan, 2.0), (3.0, 4.0), (5.0, 6.0)), REF[1])
    with pytest.raises(AuthError):
        codec.decode_wheel_reference(codec.reference_payloads(*bad, 7 * TS, TS, 0.0, 0.0, 0.0,
                                                              None)[0], TS, AUTH)


def test_a_tagged_reference_verifies_fast_and_slow():
    want = (7 * TS, TS, *REF)
    assert codec.decode_wheel_reference(_reference(), TS, AUTH) == want
    with pytest.raises(AuthError):
        codec.decode_wheel_reference(_reference(), TS, OTHER)
    # the same message from rclpy (the slow path): point 0's effort is the tag
    stamp, dt, ref0, ref1 = want
    msg = cv.wheel_reference(stamp, dt, *ref0, *ref1)
    with pytest.raises(AuthError):  # untagged
        codec.decode_wheel_reference(codec.serialize(msg), TS, AUTH)
    values = tuple(v for point in REF for pair in point for v in pair)
    msg.points[0].effort = [AUTH.reference_tag(stamp, dt, values)]
    assert codec.decode_wheel_reference(codec.serialize(msg), TS, AUTH) == want


def test_tags_of_one_kind_never_verify_as_another():
    values = (1.0, 2.0, 0.5, 0.25, 3.0, 4.0, 7.0, 8.0, 0.1, 0.2)
    state = AUTH.state_tag(7 * TS, values)
    ref = AUTH.reference_tag(7 * TS, TS, (*values, 0.0, 0.0))
    cmd = AUTH.tag(0, 7 * TS, 1.0, 2.0)
    assert len({state, ref, cmd}) == 3
    assert all(0 < t < 2**48 and t == int(t) for t in (state, ref, cmd))


def _mac(key: bytes, data: bytes) -> float:  # docs/protocol.md, "Verifying what it reads"
    return float(int.from_bytes(hashlib.blake2b(data, key=key, digest_size=6).digest(),
                                "little"))


def test_the_documented_lines_and_the_example_verify_the_same():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    spec = importlib.util.spec_from_file_location("pi_controller",
                                                  ROOT / "examples" / "pi_controller.py")
    assert spec is not None and spec.loader is not None
    pi = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pi)
    assert pi.PROTOCOL == c.PROTOCOL
    key = bytes.fromhex(KEY)
    st = deserialize_message(_state(), JointState)
    ref = deserialize_message(_reference(), JointTrajectory)
    t = 7 * TS
    assert st.effort[2] == _mac(key, struct.pack("<Bq10d", 2, t, *st.position, *st.velocity,
                                                 *st.effort[:2]))
    p0, p1 = ref.points
    assert list(p0.effort) == [_mac(key, struct.pack(
        "<Bqq12d", 3, t, TS, *p0.positions, *p0.velocities, *p0.accelerations,
        *p1.positions, *p1.velocities, *p1.accelerations))]
    assert pi.verified(key, 0, t, st) and pi.verified(key, 1, t, ref)
    assert pi.verified(b"", 0, t, st)  # no key: nothing to verify
    forged = deserialize_message(_state(auth=OTHER), JointState)
    assert not pi.verified(key, 0, t, forged)
    assert not pi.verified(key, 1, t, deserialize_message(_reference(auth=None),
                                                          JointTrajectory))


# --- the operator inputs and the recorder's progress ------------------------------------
def test_operator_inputs_and_progress_verify_under_their_key_only_fast_and_slow():
    from rclpy.serialization import deserialize_message, serialize_message

    t = 1_700_000_000_123_456_789  # (a front-end's wall clock)
    steer, vel, prog = codec.steering(t, 0.25, AUTH), codec.cmd_vel(t, 0.5, -0.1, AUTH), \
        codec.progress(7 * TS, AUTH)
    assert codec.decode_steering(steer, AUTH) == (t, 0.25)
    assert codec.decode_twist_stamped(vel, AUTH) == (t, 0.5, -0.1)
    assert codec.decode_progress(prog, AUTH) == 7 * TS
    # the same messages through rclpy (another layout: the slow path)
    for data, cls, dec in ((steer, c.TOPICS[c.STEERING_ANGLE].msg_class, codec.decode_steering),
                           (vel, c.TOPICS[c.CMD_VEL].msg_class, codec.decode_twist_stamped)):
        msg = deserialize_message(data, cls)
        if hasattr(msg, "velocity"):
            msg.velocity = [0.0]  # (a layout the encoder does not make)
        assert dec(serialize_message(msg), AUTH)[0] == t
    for data, dec, field in ((steer, codec.decode_steering, r"effort\[0\]"),
                             (vel, codec.decode_twist_stamped, r"angular\.x"),
                             (prog, codec.decode_progress, r"vector\.x")):
        assert dec(data) is not None  # (no key: not looked at)
        with pytest.raises(AuthError, match=field + r" \(tag\).*forged, or from another run"):
            dec(data, OTHER)
    for forged, dec in ((codec.steering(t, 0.25), codec.decode_steering),
                        (codec.steering(t, 0.25, OTHER), codec.decode_steering),
                        (codec.cmd_vel(t, 0.5, -0.1), codec.decode_twist_stamped),
                        (codec.progress(7 * TS), codec.decode_progress),
                        (codec.progress(7 * TS, OTHER), codec.decode_progress)):
        with pytest.raises(AuthError):
            dec(forged, AUTH)


def test_a_changed_operator_value_or_stamp_does_not_verify():
    t = 5 * TS
    steer = codec.steering(t, 0.25, AUTH)
    tag = AUTH.steering_tag(t, 0.25)
    for data in (codec.steering(t, 0.3)[:-8] + steer[-8:],  # another angle, the genuine tag
                 codec.steering(t + 1, 0.25)[:-8] + steer[-8:]):  # another stamp
        with pytest.raises(AuthError):
            codec.decode_steering(data, AUTH)
    assert AUTH.cmd_vel_tag(t, 0.5, 0.1) != AUTH.cmd_vel_tag(t, 0.5, 0.2)
    assert AUTH.cmd_vel_tag(t, 0.5, 0.1) != AUTH.cmd_vel_tag(t + 1, 0.5, 0.1)
    assert AUTH.progress_tag(t) != AUTH.progress_tag(t + TS)
    # one kind's tag never verifies as another's (domain bytes 4, 5, 6)
    assert len({tag, AUTH.cmd_vel_tag(t, 0.25, 0.0), AUTH.progress_tag(t),
                AUTH.tag(0, t, 0.25, 0.0)}) == 4


def test_the_replay_window_takes_strictly_newer_stamps_only():
    from epw_msgs_py.auth import Freshness

    w = Freshness()
    assert w.take(10) and w.last == 10
    assert not w.take(10) and not w.take(9)  # the same message again, an older one
    assert w.take(11) and not w.take(10) and w.last == 11


def test_a_senders_stamps_increase_strictly_even_when_its_clock_does_not():
    from epw_msgs_py.auth import SenderClock

    ticks = iter([100, 100, 90, 200])
    stamp = SenderClock(lambda: next(ticks))
    assert [stamp(), stamp(), stamp(), stamp()] == [100, 101, 102, 200]


def test_key_files_are_private_and_hold_a_well_formed_key(tmp_path, monkeypatch):
    from epw_msgs_py.auth import KEY_ENV, auth_from, load_key, write_key

    f = tmp_path / "command.key"
    write_key(f, KEY)
    assert f.stat().st_mode & 0o777 == 0o600 and load_key(f) == KEY
    assert auth_from(str(f)).steering_tag(1, 0.1) == AUTH.steering_tag(1, 0.1)
    f.chmod(0o640)
    with pytest.raises(ContractError, match="0600"):
        load_key(f)
    f.chmod(0o600)
    f.write_text("abc\n")
    with pytest.raises(ContractError, match="hex digits"):
        load_key(f)
    with pytest.raises(ContractError, match="cannot be read"):
        load_key(tmp_path / "none")
    monkeypatch.setenv(KEY_ENV, KEY)  # no file: the environment's
    assert auth_from(None) is not None
    monkeypatch.delenv(KEY_ENV)
    assert auth_from(None) is None


def test_the_launcher_gives_the_key_to_the_keyed_processes_only():
    from epw_sil.launcher import KEYED, key_scoped

    env = {"EPW_COMMAND_KEY": KEY, "PATH": "/bin"}
    for name in ("plant", "controller", "trajectory", "recorder", "live"):
        assert name in KEYED and key_scoped(env, name)["EPW_COMMAND_KEY"] == KEY
    assert key_scoped(env, "replay") == {"PATH": "/bin"}
