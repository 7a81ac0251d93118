"""Where the node records and logs: the bag directory of a run and the Rerun sink.

``record.path`` and ``rerun.path`` name either the output itself or an existing directory
that gets a new ``ergorow_<YYYYmmdd_HHMMSS>`` entry per run (``_1``, ``_2``, ... if that
exists already), so one parameters file serves every session.
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from pathlib import Path

from ergorow_ros.bag import RELIABLE, SENSOR_DATA, BagWriter
from ergorow_ros.model.params import SegmentParams
from ergorow_ros.msgs.convert import INPUT_TOPICS
from ergorow_ros.msgs.outputs import EVENT_TOPICS
from ergorow_ros.msgs.recording import open_recording
from ergorow_ros.ros.parameters import NodeSettings
from ergorow_ros.topics import MARKER_ARRAY_TYPE, MARKERS
from ergorow_ros.viz import RerunLogger


def run_path(path: str, suffix: str = '', namespace: str = '') -> Path:
    """``path`` itself, or a new ``ergorow_<YYYYmmdd_HHMMSS><suffix>`` in it if a directory.

    An empty ``path`` means the current directory. A node in a namespace (``/erg1``) gets
    ``ergorow_erg1_<YYYYmmdd_HHMMSS><suffix>``, so nodes of one process do not collide.
    """
    base = Path(path or '.')
    if not base.is_dir():
        return base
    label = namespace.strip('/').replace('/', '_')
    stem = f"ergorow_{label + '_' if label else ''}{datetime.now():%Y%m%d_%H%M%S}"
    candidate, k = base / f'{stem}{suffix}', 1
    while candidate.exists():
        candidate, k = base / f'{stem}_{k}{suffix}', k + 1
    return candidate


def open_node_recording(s: NodeSettings, resolve: Callable[[str], str],
                        namespace: str = '') -> BagWriter | None:
    """The node's bag (inputs, outputs, strokes, diagnostics), or None without record.path.

    Inputs are declared with the QoS the node subscribes with: the offers of publishers
    that appear later are unknown when the bag is opened.
    """
    if not s.record_path:
        return None
    qos = RELIABLE if s.reliable_inputs else SENSOR_DATA
    return open_recording(run_path(s.record_path, namespace=namespace), resolve=resolve,
                          input_qos=dict.fromkeys(INPUT_TOPICS, (qos,)),
                          extra_topics={**EVENT_TOPICS, **({MARKERS: MARKER_ARRAY_TYPE}
                                                           if s.marker_rate_hz else {})},
                          max_bag_size=s.max_bag_size,
                          max_bag_duration_s=s.max_bag_duration_s)


def open_rerun(s: NodeSettings, params: SegmentParams,
               namespace: str = '') -> RerunLogger | None:
    """The Rerun logger of ``rerun.mode`` with the static scene logged, or None for 'off'."""
    if s.rerun_mode == 'off':
        return None
    sinks = {'file': {'rrd_path': run_path(s.rerun_path, '.rrd', namespace)},
             'spawn': {'spawn': True},
             'connect': {'connect_url': s.rerun_url}, 'serve': {'serve_port': s.rerun_port}}
    logger = RerunLogger(**sinks[s.rerun_mode])
    logger.log_static(params)
    return logger
