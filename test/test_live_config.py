"""The node's pipeline parameters, shared with ``ergorow process --online`` (no middleware)."""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

import numpy as np
import pytest
import yaml

from ergorow_ros.cli import main
from ergorow_ros.errors import ParameterError
from ergorow_ros.estimation.adaptive import AdaptiveFilter
from ergorow_ros.estimation.config import LocalPolyFilter
from ergorow_ros.ros.parameters import SPEC_BY_NAME, settings_from_values
from ergorow_ros.stream.live_config import (
    PIPELINE_DEFAULTS,
    pipeline_from_values,
    read_params_file,
)
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig


def test_the_defaults_are_the_nodes_and_give_the_live_adaptive_setting():
    for name, default in PIPELINE_DEFAULTS.items():
        assert SPEC_BY_NAME[name].default == default, name
    assert pipeline_from_values({}) == PipelineConfig.adaptive()
    assert settings_from_values({}).pipeline == pipeline_from_values({})


def test_modes():
    fixed = pipeline_from_values({'estimator.mode': 'fixed', 'estimator.window_s': 0.3})
    assert fixed.filt == LocalPolyFilter(0.3, 3, 0.06)
    channels = pipeline_from_values({'estimator.mode': 'channels',
                                     'estimator.start_windows': ['q1:0.4', 'seat_fz:0.1']})
    assert isinstance(channels.filt, AdaptiveFilter) and not channels.filt.adapt
    assert dict(channels.filt.start_windows) == {'q1': 0.4, 'seat_fz': 0.1}
    adaptive = pipeline_from_values({'estimator.order': 4, 'estimator.lag_s': 0.08})
    assert adaptive.filt.adapt and (adaptive.filt.order, adaptive.filt.lag_s) == (4, 0.08)


@pytest.mark.parametrize(('values', 'match'), [
    ({'estimator.mode': 'kalman'}, 'estimator.mode'),
    ({'estimator.start_windows': ['q9:0.2']}, 'start_windows'),
    ({'estimator.start_windows': ['q1:-1']}, 'start_windows'),
    ({'estimator.start_windows': ['q1']}, 'start_windows'),
    ({'estimator.window_s': 0.1, 'estimator.lag_s': 0.2}, 'lag_s'),   # checked in any mode
])
def test_bad_values_name_the_parameter(values, match):
    with pytest.raises(ParameterError, match=match):
        pipeline_from_values(values)


def test_params_file_wildcard_then_own_entry(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'estimator': {'lag_s': 0.05, 'order': 4}}},
        'ergorow': {'ros__parameters': {'estimator.lag_s': 0.04, 'record': {'path': 'x'},
                                        'input': {'handle_height_m': 1}}},
        'other': {'ros__parameters': {'estimator': {'order': 2}}}}))
    values = read_params_file(path)
    assert values == {'estimator.lag_s': 0.04, 'estimator.order': 4,
                      'input.handle_height_m': 1.0}
    assert isinstance(values['input.handle_height_m'], float)
    # the bundled file gives exactly the defaults
    bundled = read_params_file('config/ergorow_node.yaml')
    assert pipeline_from_values(bundled) == pipeline_from_values({})


@pytest.mark.parametrize(('tree', 'match'), [
    ({'other': {'ros__parameters': {}}}, 'no entry'),
    ({'ergorow': {'parameters': {}}}, 'ros__parameters'),
    ({'ergorow': {'ros__parameters': {'estimator': {'order': 3.5}}}}, 'estimator.order'),
    ({'ergorow': {'ros__parameters': {'input': {'name_map': 'a:q1'}}}}, 'input.name_map'),
    ([1, 2], 'must map'),
])
def test_bad_params_files_are_clear_errors(tmp_path, tree, match):
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(tree))
    with pytest.raises(ParameterError, match=match):
        read_params_file(path)


def test_process_online_refuses_pipeline_options_and_a_lone_params_file(tmp_path, capsys):
    for argv, text in ((['--online', '--order', '3'], 'instead of --order'),
                       (['--online', '--handle-height', '0.3'], 'instead of --handle-height'),
                       (['--params-file', 'config/ergorow_node.yaml'], 'needs --online'),
                       (['--estimator', 'adaptive', '--window-s', '0.2'], '--window-s')):
        try:
            status = main(['process', 'bags/scenario_a', '-o', str(tmp_path / 'x'), '-q',
                           *argv])
        except SystemExit as err:
            status = err.code
        assert status == 2 and text in capsys.readouterr().err, argv
        assert not (tmp_path / 'x').exists()


def test_online_and_offline_defaults_differ_by_more_than_rounding():
    """What the --online test relies on: another lag or the offline setting changes the
    rows by far more than the estimator's rounding (1e-9 N m and below)."""
    from ergorow_ros.synth import SynthConfig, synthesize

    s = synthesize(SynthConfig(strokes=2))
    out = []
    for config in (PipelineConfig.adaptive(), pipeline_from_values({'estimator.lag_s': 0.05})):
        pipe = Pipeline(config)
        z = np.zeros_like(s.handle_fy)
        pipe.push_joint_states(s.joint_stamp_ns, s.joint_names, s.joint_position)
        pipe.push_handle(s.handle_stamp_ns, 'ergometer', np.stack([z, s.handle_fy,
                                                                   s.handle_fz], 1))
        pipe.push_seat(s.seat_stamp_ns, 'ergometer', np.stack([z, z, s.seat_fz], 1))
        out.append(pipe.flush())
    common, a, b = np.intersect1d(out[0].stamp_ns, out[1].stamp_ns, return_indices=True)
    assert common.size > 300
    assert np.nanmax(np.abs(out[0].torques[a] - out[1].torques[b])) > 1e-3
