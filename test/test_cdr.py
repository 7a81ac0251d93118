"""Batch CDR codecs against rclpy's serialisation, on randomised messages."""

import struct

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ergorow_ros.msgs import cdr, convert

T0 = 1_700_000_000_000_000_000


def _text(rng, length):
    return ''.join(chr(c) for c in rng.integers(97, 123, length))


def random_wrench(rng, frame_len):
    t = int(T0 + rng.integers(0, 10**12)) if rng.random() < 0.9 else int(rng.integers(0, 10**9))
    return convert.wrench(t, rng.normal(size=3) * 500, _text(rng, frame_len),
                          rng.normal(size=3) * 50)


def random_joint_state(rng, n_names, n_pos, n_vel, n_eff, frame_len):
    msg = JointState()
    msg.header.stamp = convert.ns_to_stamp(int(T0 + rng.integers(0, 10**12)))
    msg.header.frame_id = _text(rng, frame_len)
    msg.name = [_text(rng, int(rng.integers(0, 14))) for _ in range(n_names)]
    msg.position = [float(v) for v in rng.normal(size=n_pos)]
    msg.velocity = [float(v) for v in rng.normal(size=n_vel)]
    msg.effort = [float(v) for v in rng.normal(size=n_eff)]
    return msg


def big_endian(msg) -> bytes:
    """A reference big-endian XCDR1 writer for the two input types (not rclpy's)."""
    out = bytearray(b'\0\0\0\0')

    def put(fmt, *values):
        size = struct.calcsize('>' + fmt.lstrip('0123456789')[0])
        while (len(out) - 4) % min(size, 8):
            out.append(0xAB)  # padding is never read
        out.extend(struct.pack('>' + fmt, *values))

    def string(text):
        raw = text.encode() + b'\0'
        put('I', len(raw))
        out.extend(raw)

    put('iI', msg.header.stamp.sec, msg.header.stamp.nanosec)
    string(msg.header.frame_id)
    if isinstance(msg, WrenchStamped):
        w = msg.wrench
        put('6d', w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z)
    else:
        put('I', len(msg.name))
        for name in msg.name:
            string(name)
        for values in (msg.position, msg.velocity, msg.effort):
            put('I', len(values))
            if len(values):
                put(f'{len(values)}d', *values)
    return bytes(out)


def test_wrenches_equal_rclpy_for_frame_ids_of_every_length():
    rng = np.random.default_rng(0)
    msgs = [random_wrench(rng, length) for length in range(0, 25) for _ in range(3)]
    rng.shuffle(msgs)
    one_sensor = [random_wrench(rng, 9) for _ in range(30)]  # one length and frame id
    for m in one_sensor:
        m.header.frame_id = 'ergometer'
    for batch in (msgs, one_sensor, one_sensor[:1]):
        check_wrenches([serialize_message(m) for m in batch])


def check_wrenches(datas):
    out = cdr.decode_wrenches(datas)
    assert out.ok.all() and not out.errors
    for k, data in enumerate(datas):
        want = deserialize_message(data, WrenchStamped)
        assert out.stamp_ns[k] == convert.stamp_to_ns(want.header.stamp)
        assert out.frame_id[k] == want.header.frame_id
        f, m = want.wrench.force, want.wrench.torque
        np.testing.assert_array_equal(out.wrench[k], [f.x, f.y, f.z, m.x, m.y, m.z])


def test_joint_states_equal_rclpy_for_every_layout():
    rng = np.random.default_rng(1)
    msgs = []
    for frame_len in range(0, 10):
        for n_names, n_pos in ((0, 0), (1, 1), (3, 3), (7, 7), (2, 0), (0, 5)):
            for n_vel, n_eff in ((0, 0), (n_pos, 0), (0, n_pos), (1, 2)):
                msgs.append(random_joint_state(rng, n_names, n_pos, n_vel, n_eff, frame_len))
    fixed = random_joint_state(rng, 7, 7, 0, 0, 9)  # a sensor: same names, many stamps
    for _ in range(40):
        m = random_joint_state(rng, 0, 7, 0, 0, 9)
        m.name, m.header.frame_id = fixed.name, fixed.header.frame_id
        msgs.insert(int(rng.integers(0, len(msgs))), m)
    datas = [serialize_message(m) for m in msgs]
    out = cdr.decode_joint_states(datas)
    assert out.ok.all() and not out.errors
    for k, data in enumerate(datas):
        want = deserialize_message(data, JointState)
        assert out.stamp_ns[k] == convert.stamp_to_ns(want.header.stamp)
        assert out.names[k] == tuple(want.name)
        np.testing.assert_array_equal(out.position[k], np.asarray(want.position, float))


def test_big_endian_messages_decode_alike():
    rng = np.random.default_rng(2)
    wrenches = [random_wrench(rng, length) for length in range(0, 12)]
    joints = [random_joint_state(rng, 3, 3, 1, 0, length) for length in range(0, 12)]
    for msgs, decode, fields in ((wrenches, cdr.decode_wrenches, 'wrench'),
                                 (joints, cdr.decode_joint_states, 'position')):
        little = [serialize_message(m) for m in msgs]
        big = [big_endian(m) for m in msgs]
        mixed = [b if k % 2 else s for k, (s, b) in enumerate(zip(little, big))]
        want, got = decode(little), decode(mixed)
        assert got.ok.all()
        np.testing.assert_array_equal(got.stamp_ns, want.stamp_ns)
        np.testing.assert_array_equal(np.vstack(getattr(got, fields)),
                                      np.vstack(getattr(want, fields)))


def test_damaged_messages_are_reported_and_the_others_decode():
    rng = np.random.default_rng(3)
    good = serialize_message(random_wrench(rng, 9))
    datas = [good, good[:40], b'\x00\x01\x00\x00\x07', b'\x01\x07' + good[2:], good]
    out = cdr.decode_wrenches(datas)
    assert out.ok.tolist() == [True, False, False, False, True]
    assert [k for k, _ in out.errors] == [1, 2, 3]
    assert all('CdrError' in reason or 'encapsulation' in reason or 'bytes' in reason
               for _, reason in out.errors)
    joint = serialize_message(random_joint_state(rng, 7, 7, 0, 0, 9))
    out = cdr.decode_joint_states([joint, joint[:50], b'\x00\x01\x00\x00\x07', joint])
    assert out.ok.tolist() == [True, False, False, True]
    assert len(out.names[3]) == 7


@pytest.mark.parametrize('k', [0, 1, 8, 24])
def test_encoder_output_is_what_rclpy_reads(k):
    rng = np.random.default_rng(4 + k)
    names = [_text(rng, int(rng.integers(0, 12))) for _ in range(k)]
    stamps = T0 + rng.integers(0, 10**12, 30)
    values = [rng.normal(size=(30, k)) for _ in range(3)]
    values[0][3] = np.nan
    encoder = cdr.JointStateEncoder(names, 'ergometer')
    datas = encoder.encode(stamps, *values)
    for row, data in enumerate(datas):
        msg = deserialize_message(data, JointState)
        want = convert.joint_state(int(stamps[row]), names, values[0][row], values[1][row],
                                   values[2][row])
        assert serialize_message(msg) == serialize_message(want) or (
            deserialize_message(serialize_message(want), JointState) == msg)
        assert tuple(msg.name) == tuple(names) and msg.header.frame_id == 'ergometer'
        assert convert.stamp_to_ns(msg.header.stamp) == stamps[row]
        for field, v in zip(('position', 'velocity', 'effort'), values):
            np.testing.assert_array_equal(np.asarray(getattr(msg, field)), v[row])
    back = cdr.decode_joint_states(datas)
    np.testing.assert_array_equal(back.stamp_ns, stamps)
    np.testing.assert_array_equal(np.reshape(back.position, (30, k)), values[0])


@pytest.mark.parametrize('endian', ['little', 'big'])
def test_a_nanosec_of_1e9_or_more_is_an_invalid_stamp_and_the_others_decode(endian):
    """Uniform wrench batches (the fast path), mixed ones and joint states alike: the
    message with nanosec >= 1e9 is not ok, counted as invalid_stamp, never moved by whole
    seconds; the messages around it decode as alone."""
    rng = np.random.default_rng(5)
    encode = serialize_message if endian == 'little' else big_endian

    def with_nanosec(msg, nanosec):
        msg.header.stamp.nanosec = nanosec
        return msg

    wrenches = [random_wrench(rng, 9) for _ in range(5)]
    for w in wrenches:
        w.header.frame_id = 'ergometer'  # one length and frame: the uniform fast path
    bad = [with_nanosec(random_wrench(rng, 9), 1_000_000_000),
           with_nanosec(random_wrench(rng, 9), 4_294_967_295)]
    for b in bad:
        b.header.frame_id = 'ergometer'
    for batch in ([*wrenches[:2], bad[0], *wrenches[2:], bad[1]],
                  [wrenches[0], random_wrench(rng, 3), bad[0]]):
        out = cdr.decode_wrenches([encode(m) for m in batch])
        alone = cdr.decode_wrenches([encode(m) for m in batch if m not in bad])
        assert out.ok.tolist() == [m not in bad for m in batch]
        assert out.invalid_stamps == sum(m in bad for m in batch)
        assert all(reason.startswith('invalid_stamp: ') for _, reason in out.errors)
        np.testing.assert_array_equal(out.stamp_ns[out.ok], alone.stamp_ns)
        np.testing.assert_array_equal(out.wrench[out.ok], alone.wrench)
    joints = [random_joint_state(rng, 7, 7, 0, 0, 9) for _ in range(4)]
    joints[2] = with_nanosec(joints[2], 1_500_000_000)
    out = cdr.decode_joint_states([encode(m) for m in joints])
    assert out.ok.tolist() == [True, True, False, True] and out.invalid_stamps == 1
    assert out.errors[0][0] == 2 and 'nanosec=1500000000' in out.errors[0][1]
    np.testing.assert_array_equal(out.stamp_ns[out.ok], [convert.stamp_to_ns(m.header.stamp)
                                                         for k, m in enumerate(joints)
                                                         if k != 2])
