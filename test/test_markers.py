"""``rower/markers``: the MarkerArray of the stick rower, read back from an output bag with
rosbags and mcap_ros2 and checked against the forward kinematics and the forces."""

import itertools
import os
from pathlib import Path

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from visualization_msgs.msg import Marker, MarkerArray

from ergorow_ros.errors import ParameterError
from ergorow_ros.model import joint_positions, paper_params, scene
from ergorow_ros.model.kinematics import mirror_left
from ergorow_ros.msgs import markers
from ergorow_ros.msgs.markers import MARKER_IDS, MarkerEncoder
from ergorow_ros.offline.process import process_bag
from ergorow_ros.offline.synth_bag import write_synth_bag
from ergorow_ros.stream.results import Results
from ergorow_ros.synth import SynthConfig, synthesize

PARAMS = paper_params()
RATE_HZ = 30.0


@pytest.fixture(scope='module')
def processed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('markers')
    bag = write_synth_bag(synthesize(SynthConfig(strokes=3, seed=3)), tmp / 'in',
                          namespace='/erg1')
    return process_bag(bag, tmp / 'out', progress=False, rerun=False, marker_rate_hz=RATE_HZ)


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def xyz(points):
    return np.array([[p.x, p.y, p.z] for p in points])


@pytest.fixture(scope='module')
def read_back(processed):
    """Every /erg1/rower/markers array (rosbags, hash-checked) and filtered q by stamp."""
    with AnyReader([processed.bag]) as reader:
        conns = {c.topic: c for c in reader.connections}
        marker_conn = conns['/erg1/rower/markers']
        assert marker_conn.msgtype == 'visualization_msgs/msg/MarkerArray'
        arrays, q = [], {}
        for conn, _, raw in reader.messages([marker_conn, conns['/erg1/kinematics/filtered']]):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn is marker_conn:
                arrays.append(msg)
            else:
                q[stamp_ns(msg.header)] = np.array(msg.position)
    return arrays, q, marker_conn


def test_markers_are_decimated_and_stamped_with_kinematic_samples(processed, read_back):
    arrays, q, conn = read_back
    stamps = np.array([stamp_ns(a.markers[0].header) for a in arrays])
    assert set(stamps) <= set(q), 'every pose is a kinematic sample'
    bins = stamps // round(1e9 / RATE_HZ)
    assert np.all(np.diff(bins) >= 1), 'at most one pose per 1/30 s of sensor time'
    span_s = (processed.results.stamp_ns[-1] - processed.results.stamp_ns[0]) * 1e-9
    assert len(arrays) == pytest.approx(span_s * RATE_HZ, abs=2)
    assert [p.reliability.name for p in conn.ext.offered_qos_profiles] == ['RELIABLE']


def test_marker_layout(read_back):
    arrays, _, _ = read_back
    first = arrays[0].markers
    assert [m.id for m in first] == list(MARKER_IDS.values())
    assert {m.ns for m in first} == {'rower'}
    assert {m.header.frame_id for m in first} == {'ergometer'}
    types = {name: first[i].type for name, i in MARKER_IDS.items()}
    assert types == {'segments': Marker.LINE_LIST, 'joints': Marker.SPHERE_LIST,
                     'seat': Marker.CUBE, 'handle': Marker.CYLINDER,
                     'handle_on_hand_r': Marker.ARROW, 'handle_on_hand_l': Marker.ARROW,
                     'seat_on_hip': Marker.ARROW, 'rail': Marker.LINE_STRIP,
                     'stretcher': Marker.LINE_STRIP}
    assert {m.action for m in first} == {Marker.ADD}
    assert all(m.color.a == 1.0 and m.scale.x > 0 for m in first)
    assert len(first[0].points) == 16 and len(first[0].colors) == 16


def test_marker_geometry_is_the_forward_kinematics(read_back, processed):
    arrays, q, _ = read_back
    res = processed.results
    for array in arrays[::7]:
        m = array.markers
        t = stamp_ns(m[0].header)
        right = joint_positions(q[t], PARAMS)                      # ankle .. hand (right)
        joints = np.concatenate([right, mirror_left(right[5:7])])  # + left elbow, hand
        np.testing.assert_allclose(xyz(m[MARKER_IDS['joints']].points), joints, atol=1e-9)
        ends = xyz(m[MARKER_IDS['segments']].points).reshape(8, 2, 3)
        pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (4, 7), (7, 8)]
        np.testing.assert_allclose(ends, joints[pairs], atol=1e-9)
        assert abs(joints[2, 2]) < 1e-9                            # hip on the seat, z = 0
        handle = m[MARKER_IDS['handle']].pose.position
        np.testing.assert_allclose([handle.x, handle.y, handle.z],
                                   (joints[6] + joints[8]) / 2, atol=1e-9)
        seat = m[MARKER_IDS['seat']]
        assert seat.pose.position.z + seat.scale.z / 2 == pytest.approx(joints[2, 2], abs=1e-9)
        k = int(np.searchsorted(res.stamp_ns, t))
        fy, fz, fseat = res.handle_fy[k], res.handle_fz[k], res.seat_fz[k]
        for name, hand in (('handle_on_hand_r', 6), ('handle_on_hand_l', 8)):
            start, end = xyz(m[MARKER_IDS[name]].points)
            np.testing.assert_allclose(start, joints[hand], atol=1e-9)
            # the handle's reaction on the hand, half the pull each, 1 m per 1000 N
            np.testing.assert_allclose(end - start, [0, -fy / 2e3, -fz / 2e3], atol=1e-9)
        start, end = xyz(m[MARKER_IDS['seat_on_hip']].points)
        np.testing.assert_allclose(start, joints[2], atol=1e-9)
        np.testing.assert_allclose(end - start, [0, 0, fseat / 1e3], atol=1e-9)
    pulls = [xyz(a.markers[MARKER_IDS['handle_on_hand_r']].points) for a in arrays]
    assert max(e[1] - s[1] for s, e in pulls) > 0.4, 'in the drive the chain pulls towards +y'


def test_markers_decode_with_mcap_ros2_and_output_is_zstd(processed):
    (mcap,) = sorted(processed.bag.glob('*.mcap'))
    with open(mcap, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
        decoded = [msg for _, _, _, msg in reader.iter_decoded_messages(
            topics=['/erg1/rower/markers'])]
    assert len(decoded) > 10
    assert decoded[0].markers[0].header.frame_id == 'ergometer'
    assert len(decoded[0].markers[MARKER_IDS['joints']].points) == 9


def small_results(n=300, seed=0):
    rng = np.random.default_rng(seed)
    stamp = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(4_000_000, 6_000_000, n))
    q = np.radians([150, 80, 95, 95, 40, 0, 40, 0]) + 0.05 * rng.standard_normal((n, 8))
    z = np.zeros((n, 8))
    return Results(stamp.astype(np.int64), q, z, z, 500 + rng.standard_normal(n),
                   -900 + rng.standard_normal(n), -80 + rng.standard_normal(n), z)


def test_chunked_encoding_equals_one_pass():
    res = small_results()
    whole = MarkerEncoder(PARAMS).encode(res)
    chunked_encoder, chunked = MarkerEncoder(PARAMS), []
    cuts = [0, 1, 2, 50, 51, 170, 300]
    for a, b in itertools.pairwise(cuts):
        chunked += chunked_encoder.encode(res.take(np.arange(a, b)))
    assert [t for t, _ in whole] == [t for t, _ in chunked]
    for (_, x), (_, y) in zip(whole, chunked, strict=True):
        a, b = deserialize_message(x, MarkerArray), deserialize_message(y, MarkerArray)
        np.testing.assert_array_equal(xyz(a.markers[1].points), xyz(b.markers[1].points))


def test_fast_path_equals_the_field_by_field_message():
    """The template-patched bytes decode to the message rclpy builds field by field."""
    res = small_results(n=40)
    encoder = MarkerEncoder(PARAMS, rate_hz=1000.0)
    (t, data), *_ = encoder.encode(res)
    fast = deserialize_message(data, MarkerArray)
    assert stamp_ns(fast.markers[0].header) == t == res.stamp_ns[0]
    values = markers._pose_values(scene.body_points(res.q[:1], PARAMS), res.handle_fy[:1],
                                  res.handle_fz[:1], res.seat_fz[:1], 1e-3)[0]
    slow = encoder.array([m.header for m in fast.markers], values)
    assert fast == deserialize_message(serialize_message(slow), MarkerArray)


def test_unfinite_poses_are_skipped_and_rates_checked():
    res = small_results(n=100)
    q = res.q.copy()
    q[:60] = np.nan
    bad = Results(res.stamp_ns, q, res.qd, res.qdd, res.seat_fz, res.handle_fy, res.handle_fz,
                  res.torques)
    out = MarkerEncoder(PARAMS).encode(bad)
    assert out and all(t >= res.stamp_ns[60] for t, _ in out)
    assert MarkerEncoder(PARAMS).encode(Results.empty()) == []
    with pytest.raises(ParameterError, match='rate_hz'):
        MarkerEncoder(PARAMS, rate_hz=0.0)


def test_process_without_markers(tmp_path):
    bag = write_synth_bag(synthesize(SynthConfig(strokes=1, seed=1)), tmp_path / 'in')
    summary = process_bag(bag, tmp_path / 'out', progress=False, rerun=False, marker_rate_hz=0,
                          compression=None)
    with AnyReader([Path(summary.bag)]) as reader:
        assert '/rower/markers' not in {c.topic for c in reader.connections}


def test_templates_build_every_time():
    """rclpy leaves CDR padding uninitialised: stale copies of earlier templates must not
    confuse the location of the fields (the sentinels are random per template)."""
    res = small_results(n=3)
    want = xyz(deserialize_message(MarkerEncoder(PARAMS).encode(res)[0][1],
                                   MarkerArray).markers[1].points)
    for _ in range(300):
        (_, data), *_ = MarkerEncoder(PARAMS).encode(res)
        got = deserialize_message(data, MarkerArray)
        np.testing.assert_array_equal(xyz(got.markers[1].points), want)
