"""The recording layout shared by the live node and the offline processor.

Inputs and outputs go into one rosbag2 bag (:class:`ergorow_ros.bag.BagWriter`): inputs with
the sensor-data QoS they were offered with (or the recorded QoS on replay), outputs and
diagnostics reliable. Topic names are resolved by the caller (``/<namespace>/joint_states``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from ergorow_ros.bag import RELIABLE, SENSOR_DATA, BagWriter, QosProfile
from ergorow_ros.msgs.convert import INPUT_TOPICS
from ergorow_ros.msgs.outputs import EVENT_TOPICS, OUTPUT_TOPICS
from ergorow_ros.topics import DIAGNOSTIC_ARRAY_TYPE, DIAGNOSTICS


def absolute(name: str) -> str:
    """A relative topic name at the root namespace."""
    return name if name.startswith('/') else '/' + name


def open_recording(path: str | Path, *, resolve: Callable[[str], str] = absolute,
                   input_qos: Mapping[str, Sequence[QosProfile]] | None = None,
                   extra_topics: Mapping[str, str] | None = None,
                   max_bag_size: int | None = None,
                   max_bag_duration_s: float | None = None,
                   compression: str | None = None) -> BagWriter:
    """Create the bag and declare every input and output topic.

    Parameters
    ----------
    path : bag directory to create (must not exist, or be empty).
    resolve : maps a relative topic name to the name recorded (the node's namespace).
    input_qos : recorded QoS per relative input topic; default sensor-data QoS.
    extra_topics : further relative topic -> type entries (e.g. ground truth, strokes).
    max_bag_size, max_bag_duration_s : split limits (bytes, s).
    compression : chunk compression, None, 'zstd' or 'lz4' (:class:`BagWriter`).
    """
    writer = BagWriter(path, max_bag_size=max_bag_size, max_bag_duration_s=max_bag_duration_s,
                       compression=compression)
    input_qos = input_qos or {}
    for topic, msgtype in INPUT_TOPICS.items():
        writer.add_topic(resolve(topic), msgtype, input_qos.get(topic, (SENSOR_DATA,)))
    for topic, msgtype in {**OUTPUT_TOPICS, **EVENT_TOPICS, **(extra_topics or {})}.items():
        writer.add_topic(resolve(topic), msgtype, (RELIABLE,))
    writer.add_topic(DIAGNOSTICS, DIAGNOSTIC_ARRAY_TYPE, (RELIABLE,))
    return writer
