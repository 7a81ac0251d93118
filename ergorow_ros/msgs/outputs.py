"""Pipeline results as ROS messages: one encoder for the live node and the offline processor.

Output topics (relative names, so a namespace per ergometer works):

* ``joint_torques`` (sensor_msgs/JointState): names ``ankle_x .. elbow_z``, effort = paper
  T1..T8 in N m;
* ``joint_moments`` (sensor_msgs/JointState): Newton-Euler net joint moments, names
  ``<joint>_<axis>`` for the joints of ``NE_JOINTS`` and axes x, y, z (ergometer frame),
  effort in N m;
* ``kinematics/filtered`` (sensor_msgs/JointState): names ``q1..q8``, position = q (rad),
  velocity = qd (rad/s), effort = qdd (rad/s^2);
* ``strokes`` (diagnostic_msgs/DiagnosticArray): one message per complete stroke (status
  ``ergorow/stroke``, metrics as key-values) and per lumbar-load alert start/end (status
  ``ergorow/lumbar_alert``).

Every header stamp is the stamp of the kinematic sample. Unused ``position``/``velocity``
arrays are filled with NaN rather than left empty: rosbags 0.11.9 cannot deserialise the CDR
that rclpy writes for an empty float64 sequence. A row whose forces are missing (a stalled
force stream) publishes the torques that do not depend on them and NaN for the others; a
row without any finite torque publishes kinematics only.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ergorow_ros.analytics import AlertEvent, StrokeSummary
from ergorow_ros.model.dynamics import TORQUE_NAMES
from ergorow_ros.model.newton_euler import NE_JOINTS
from ergorow_ros.msgs import convert
from ergorow_ros.msgs.cdr import JointStateEncoder
from ergorow_ros.stream.results import Results
from ergorow_ros.stream.stroke_tracker import StrokeReport
from ergorow_ros.topics import (
    DIAGNOSTIC_ARRAY_TYPE,
    FRAME_ID,
    GENERALIZED_NAMES,
    JOINT_MOMENTS,
    JOINT_STATE_TYPE,
    JOINT_TORQUES,
    KINEMATICS,
    STROKES,
)

MOMENT_NAMES: tuple[str, ...] = tuple(f'{j}_{a}' for j in NE_JOINTS for a in 'xyz')
"""JointState names of the ``joint_moments`` topic."""

OUTPUT_TOPICS: dict[str, str] = {
    JOINT_TORQUES: JOINT_STATE_TYPE,
    JOINT_MOMENTS: JOINT_STATE_TYPE,
    KINEMATICS: JOINT_STATE_TYPE,
}
"""Per-sample output topic -> message type."""

EVENT_TOPICS: dict[str, str] = {STROKES: DIAGNOSTIC_ARRAY_TYPE}
"""Event output topic (per stroke, per alert) -> message type."""



def published_rows(results: Results) -> np.ndarray:
    """Rows that get ``joint_torques``: those with at least one finite torque.

    A stalled force stream makes only the torques that depend on it NaN (a seat stall:
    T1..T3); the others are still published, the missing ones as NaN.
    """
    return np.isfinite(results.torques).any(axis=1)


_ENCODERS = {topic: JointStateEncoder(names, FRAME_ID) for topic, names in (
    (KINEMATICS, GENERALIZED_NAMES), (JOINT_TORQUES, TORQUE_NAMES),
    (JOINT_MOMENTS, MOMENT_NAMES))}
"""The batch encoder of each per-row output topic (:class:`~.cdr.JointStateEncoder`)."""


def encode_results(results: Results) -> Iterator[tuple[str, int, bytes]]:
    """Yield (topic, stamp_ns, CDR bytes) for every output message of ``results``.

    Per row: ``kinematics/filtered``, then, if it has a finite torque, ``joint_torques`` and
    (with Newton-Euler) ``joint_moments``. The rows are encoded a chunk at a time.
    """
    n = len(results)
    if not n:
        return
    stamps = results.stamp_ns
    torques_ok = published_rows(results)
    kinematics = _ENCODERS[KINEMATICS].encode(stamps, results.q, results.qd, results.qdd)
    ok = np.flatnonzero(torques_ok)
    nan8 = np.full((ok.size, 8), np.nan)
    torques = iter(_ENCODERS[JOINT_TORQUES].encode(stamps[ok], nan8, nan8, results.torques[ok]))
    moments = None
    if results.moments.shape[1] > 0:
        nan = np.full((ok.size, len(MOMENT_NAMES)), np.nan)
        moments = iter(_ENCODERS[JOINT_MOMENTS].encode(
            stamps[ok], nan, nan, results.moments[ok].reshape(ok.size, -1)))
    for k, t in enumerate(stamps.tolist()):
        yield KINEMATICS, t, kinematics[k]
        if torques_ok[k]:
            yield JOINT_TORQUES, t, next(torques)
            if moments is not None:
                yield JOINT_MOMENTS, t, next(moments)


STROKE_STATUS = 'ergorow/stroke'
ALERT_STATUS = 'ergorow/lumbar_alert'


def stroke_message(summary: StrokeSummary) -> tuple[int, bytes]:
    """A per-stroke summary as a DiagnosticArray (stamped at the catch) for ``strokes``.

    One status named ``ergorow/stroke`` whose key-values are the metrics of
    :class:`~ergorow_ros.analytics.StrokeSummary` (SI units in the key names) and the peak
    torques and moments (``peak.<name>_nm``, phase ``peak_phase.<name>_pct``). The drive
    force curve ``force_curve_n`` is one comma-separated value (N, 0.01 N resolution).
    """
    values = {
        'index': summary.index, 'catch_ns': summary.catch_ns, 'finish_ns': summary.finish_ns,
        'end_ns': summary.end_ns, 'rate_spm': summary.rate_spm, 'drive_s': summary.drive_s,
        'recovery_s': summary.recovery_s, 'ratio': summary.ratio,
        'drive_length_m': summary.drive_length_m, 'peak_force_n': summary.peak_force_n,
        'mean_force_n': summary.mean_force_n, 'work_j': summary.work_j,
        'drive_power_w': summary.drive_power_w, 'stroke_power_w': summary.stroke_power_w,
        'peak_power_w': summary.peak_power_w}
    values.update({k: getattr(summary, k) for k in ('catch_onset_ns', 'finish_approach_ns')
                   if getattr(summary, k) is not None})
    if summary.force_curve_n:
        values['force_curve_n'] = ','.join(f'{v:.2f}' for v in summary.force_curve_n)
    values.update({f'peak.{k}_nm': v for k, v in summary.peak_loads.items()})
    values.update({f'peak_phase.{k}_pct': v for k, v in summary.peak_load_phase_pct.items()})
    msg = convert.diagnostic_array(summary.catch_ns, [(
        STROKE_STATUS, 'ok', f'stroke {summary.index}: {summary.rate_spm:.1f} spm, '
        f'{summary.work_j:.0f} J', values)])
    return summary.catch_ns, convert.encode(msg)


def alert_status(alert: AlertEvent) -> tuple[str, str, str, dict]:
    """A lumbar-load alert event as a DiagnosticStatus tuple (WARN while active)."""
    level = 'warn' if alert.kind == 'start' else 'ok'
    return (ALERT_STATUS, level, f'{alert.name} load {alert.kind}: peak {alert.peak_nm:.0f} N m',
            {'onset_ns': alert.onset_ns, 'peak_nm': alert.peak_nm, 'peak_ns': alert.peak_ns})


def alert_message(alert: AlertEvent) -> tuple[int, bytes]:
    """A lumbar-load alert event as a DiagnosticArray for the ``strokes`` topic."""
    return alert.stamp_ns, convert.encode(convert.diagnostic_array(alert.stamp_ns,
                                                                   [alert_status(alert)]))


def report_messages(report: StrokeReport) -> list[tuple[int, bytes]]:
    """(stamp_ns, CDR bytes) of a tracker report on ``strokes``: summaries, then alerts."""
    return ([stroke_message(s) for s in report.summaries]
            + [alert_message(a) for a in report.alerts])
