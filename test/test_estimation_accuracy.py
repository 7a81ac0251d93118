"""The default online estimator against the offline Butterworth reference, on noisy data.

One short synthetic recording (8 strokes) with a fixed seed (100 Hz kinematics with 0.3 deg angle noise
and 1 mm handle noise, 500 Hz forces with 3 N noise, 5 % stamp jitter). Two independent
routes end in the same inverse dynamics:

* the pipeline with its default filter (fixed lag <= 60 ms);
* the field's offline reference: the joint states turned into q as the pipeline does, then
  the zero-lag 6 Hz Butterworth with central differences on q and on both force streams,
  evaluated at the kinematic stamps.

Both are scored against the synthesiser's exact torques on the same stamps (0.5 s dropped at
each end). docs/benchmarks.md ("Estimation accuracy") has the full grid, where the default
ranges from 5 % better to 12 % worse than the reference overall (worst at 0.2 deg noise).
"""

import numpy as np
import pytest

from ergorow_ros.estimation import LocalPolyFilter, butterworth_estimate
from ergorow_ros.model import paper_params, paper_torques
from ergorow_ros.stream.inputs import InputConfig, resolve_layout, to_generalized
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.synth import SynthConfig, synthesize

P = paper_params()
MAX_LAG_S = 0.06
# The default is 1.08x the reference overall here (1.11x at worst per torque); over seeds
# 1-5 of this configuration 0.99-1.12x (1.14x). The 0.12 s centred cubic, the previous
# default, is 1.5x: the margins separate the two.
MARGIN = 0.20          # overall torque RMSE: default <= (1 + MARGIN) x reference
TORQUE_MARGIN = 0.25   # each moving torque T1..T5, T7
EDGE_NS = 500_000_000


@pytest.fixture(scope='module')
def recording():
    return synthesize(SynthConfig(scenario='A', strokes=8, kin_rate_hz=100.0,
                                  handle_rate_hz=500.0, seat_rate_hz=500.0,
                                  angle_noise_deg=0.3, handle_noise_m=0.001,
                                  force_noise_n=3.0, seed=11))


def pipeline_torques(s, filt=None):
    chosen = {} if filt is None else {'filt': filt}
    pipe = Pipeline(PipelineConfig(formulations=('paper',), **chosen))
    pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
    zh, zs = np.zeros_like(s.handle_fy), np.zeros_like(s.seat_fz)
    pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([zh, s.handle_fy, s.handle_fz], 1))
    pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([zs, zs, s.seat_fz], 1))
    res = pipe.flush()
    return pipe.lag_s, res.stamp_ns, res.torques


def reference_torques(s):
    conv = to_generalized(s.joint_stamp_ns, s.joint_position,
                          resolve_layout(s.joint_names, {}), InputConfig(), P)
    t = conv.stamp_ns
    q, qd, qdd = butterworth_estimate(t, conv.q, t, 6.0)
    handle = butterworth_estimate(s.handle_stamp_ns, np.stack([s.handle_fy, s.handle_fz], 1),
                                  t, 6.0)[0]
    seat = butterworth_estimate(s.seat_stamp_ns, s.seat_fz[:, None], t, 6.0)[0]
    return t, paper_torques(q, qd, qdd, seat[:, 0], handle[:, 0], handle[:, 1], P)


def rmse_on_common_stamps(s, a, b):
    """Per-torque RMSE of two (stamps, torques) estimates on the stamps both have."""
    common, ia, ib = np.intersect1d(a[0], b[0], return_indices=True)
    truth = s.truth.torques[np.searchsorted(s.truth.stamp_ns, common)]
    keep = ((common >= s.joint_stamp_ns[0] + EDGE_NS) & (common <= s.joint_stamp_ns[-1] - EDGE_NS)
            & np.isfinite(a[1][ia]).all(1) & np.isfinite(b[1][ib]).all(1))
    assert keep.sum() > 0.8 * len(common)
    return [np.sqrt(np.mean((x[i][keep] - truth[keep]) ** 2, 0)) for x, i in ((a[1], ia),
                                                                              (b[1], ib))]


def overall(rmse):
    return float(np.sqrt(np.mean(rmse ** 2)))


def test_default_is_within_its_lag_budget_and_margin_of_the_reference(recording):
    s = recording
    lag_s, stamps, torques = pipeline_torques(s)
    assert lag_s <= MAX_LAG_S
    online, offline = rmse_on_common_stamps(s, (stamps, torques), reference_torques(s))
    # the reference is a meaningful yardstick: well below the size of the torques (~10 %)
    assert overall(offline) < 0.2 * np.sqrt(np.mean(s.truth.torques ** 2))
    assert overall(online) <= (1 + MARGIN) * overall(offline), (overall(online),
                                                                overall(offline))
    moving = [0, 1, 2, 3, 4, 6]                 # T6 = T8 = 0: sagittal arms (flare 0)
    np.testing.assert_array_equal(offline[[5, 7]], 0.0)
    assert np.all(online[moving] <= (1 + TORQUE_MARGIN) * offline[moving]), (online, offline)


def test_margin_rejects_a_causal_filter(recording):
    """The comparison discriminates: a zero-lag (newest-sample) cubic fails it by far."""
    s = recording
    _, stamps, torques = pipeline_torques(s, LocalPolyFilter(0.12, 3, 0.0))
    online, offline = rmse_on_common_stamps(s, (stamps, torques), reference_torques(s))
    assert overall(online) > 2 * (1 + MARGIN) * overall(offline)
