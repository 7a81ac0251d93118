"""Per-sample results of a bag for the exports: processed in memory, checked against the bag.

A bag given to ``export-opensim`` or ``export-csv`` may be an input bag (a recording, an
``import-c3d`` or ``synth`` bag) or an output bag of ``ergorow process`` (which holds its
inputs too). Either way its input topics go through :func:`process_bag` (the same pipeline,
zero lag unless other options are given), because an output bag does not record everything
the exports need (the filtered forces at the kinematic stamps). When the bag holds outputs of
an earlier run, those are compared with this run's: a difference means the bag was processed
with other options or another segment table, and is reported, since the export follows the
options given now.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import tempfile

import numpy as np

from ergorow_ros.bag import BagReader
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.msgs import convert
from ergorow_ros.offline.process import process_bag
from ergorow_ros.stream.pipeline import PipelineConfig
from ergorow_ros.stream.results import Results
from ergorow_ros.topics import JOINT_MOMENTS, KINEMATICS

SAME_RUN_TOLERANCE = 1e-6
"""Relative difference (of the peak) below which recorded outputs count as this run's: far
above the rounding of two runs of the same pipeline, far below the effect of another filter
or segment table (1e-3 and up)."""


@dataclass(frozen=True)
class BagResults:
    """Results of a bag and what is known about their provenance."""

    results: Results
    namespace: str
    recorded: dict[str, float] = field(default_factory=dict)
    """Output topic -> largest difference of the bag's recorded values from this run's,
    relative to this run's peak (NaN when no stamp is shared); empty for an input bag."""
    problems: list[str] = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)

    def lines(self) -> list[str]:
        """What to tell the user about the results' origin."""
        out = [f'results: {len(self.results)} samples']
        for topic, diff in self.recorded.items():
            if diff <= SAME_RUN_TOLERANCE:
                out.append(f'  the bag\'s recorded {topic} agree with this run '
                           f'(largest difference {diff:.1e} of the peak)')
            else:
                out.append(f'  warning: the bag\'s recorded {topic} differ from this run by '
                           f'{diff:.3g} of the peak: it was processed with other options or '
                           'segment table; this export uses the ones given here')
        for stream, values in self.diagnostics.items():
            if values.get('rejected') or values.get('gaps'):
                out.append(f'  {stream}: rejected {values["rejected"]}, gaps {values["gaps"]}')
        out += [f'  problem: {p}' for p in self.problems]
        return out


def _recorded(reader: BagReader, topic: str, results: Results, values) -> float | None:
    if topic not in reader.topics:
        return None
    stamps, rows = [], []
    for msg in reader.messages([topic]):
        m = convert.decode(msg.data, msg.msgtype)
        stamps.append(convert.stamp_to_ns(m.header.stamp))
        rows.append(values(m))
    if not stamps:
        return None
    ours = {'kin': results.q, 'mom': results.moments.reshape(len(results), -1)}[
        'kin' if topic.endswith(KINEMATICS) else 'mom']
    common, i_rec, i_ours = np.intersect1d(np.array(stamps), results.stamp_ns,
                                           return_indices=True)
    if not len(common) or not ours.size:
        return float('nan')
    rec = np.array(rows)[i_rec]
    diff = np.nanmax(np.abs(rec - ours[i_ours]))
    return float(diff / max(np.nanmax(np.abs(ours)), 1e-300))


def bag_results(bag: str | Path, config: PipelineConfig | None = None,
                params: SegmentParams | None = None) -> BagResults:
    """Process ``bag`` in memory (see the module docstring) and return its results."""
    with tempfile.TemporaryDirectory(prefix='ergorow-export-') as tmp:
        summary = process_bag(bag, tmp, config=config or PipelineConfig.adaptive_offline(),
                              params=params, rerun=False, progress=False)
    reader = BagReader(bag)
    ns = summary.namespace
    recorded = {}
    for topic, values in ((f'{ns}/{KINEMATICS}', lambda m: np.asarray(m.position)),
                          (f'{ns}/{JOINT_MOMENTS}', lambda m: np.asarray(m.effort))):
        diff = _recorded(reader, topic, summary.results, values)
        if diff is not None:
            recorded[topic] = diff
    return BagResults(summary.results, ns, recorded, list(summary.problems),
                      summary.diagnostics)
