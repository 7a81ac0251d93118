"""config/foxglove_layout.json: a Foxglove layout that imports (well-formed JSON with the panel
config keys Foxglove uses) and whose message paths exist in an ``ergorow process`` output."""

import json
import math
import os
from pathlib import Path
import re

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')

import pytest

from ergorow_ros.model import TORQUE_NAMES
from ergorow_ros.msgs.outputs import MOMENT_NAMES
from ergorow_ros.topics import FRAME_ID, JOINT_MOMENTS, JOINT_TORQUES, MARKERS, STROKES

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / 'config' / 'foxglove_layout.json'
PANEL_TYPES = {'3D', 'Plot', 'Table', 'RawMessages'}
CAMERA_KEYS = {'distance', 'perspective', 'phi', 'target', 'targetOffset', 'targetOrientation',
               'thetaOffset', 'fovy', 'near', 'far'}
"""Foxglove's 3D ``CameraState`` (panels/ThreeDeeRender/camera.ts)."""
RENDERER_KEYS = {'cameraState', 'followTf', 'followMode', 'scene', 'publish', 'transforms',
                 'topics', 'layers', 'imageMode'}
"""Foxglove's 3D ``RendererConfig`` (panels/ThreeDeeRender/IRenderer.ts)."""
PLOT_KEYS = {'paths', 'showLegend', 'legendDisplay', 'showPlotValuesInLegend',
             'showXAxisLabels', 'showYAxisLabels', 'isSynced', 'xAxisVal', 'sidebarDimension'}
"""The required keys of Foxglove's ``PlotConfig`` (panels/Plot/config.ts)."""


@pytest.fixture(scope='module')
def layout():
    return json.loads(LAYOUT.read_text(encoding='utf-8'))


def leaves(node):
    if isinstance(node, str):
        return [node]
    assert set(node) <= {'first', 'second', 'direction', 'splitPercentage'}, node
    assert node['direction'] in ('row', 'column') and 0 < node['splitPercentage'] < 100
    return leaves(node['first']) + leaves(node['second'])


def test_layout_is_a_foxglove_layout(layout):
    assert set(layout) == {'configById', 'globalVariables', 'userNodes',
                           'linkedGlobalVariables', 'playbackConfig', 'layout'}
    ids = leaves(layout['layout'])
    assert sorted(ids) == sorted(layout['configById'])       # every panel placed once
    assert {i.split('!')[0] for i in ids} == PANEL_TYPES
    assert layout['playbackConfig']['messageOrder'] in ('receiveTime', 'headerStamp')
    for config in layout['configById'].values():
        assert config['foxglovePanelTitle']


def test_3d_panel_follows_the_ergometer_frame_side_on(layout):
    config = layout['configById']['3D!rower']
    assert set(config) - {'foxglovePanelTitle'} == RENDERER_KEYS
    assert config['followTf'] == FRAME_ID and config['followMode'] == 'follow-pose'
    assert config['topics'] == {f'/{MARKERS}': {'visible': True}}
    camera = config['cameraState']
    assert set(camera) == CAMERA_KEYS
    # Foxglove places the camera at (r sin phi sin t, -r sin phi cos t, r cos phi) about the
    # target, t = -thetaOffset (degrees): here on +x, looking along -x, nearly level
    phi, t = math.radians(camera['phi']), -math.radians(camera['thetaOffset'])
    eye = (math.sin(phi) * math.sin(t), -math.sin(phi) * math.cos(t), math.cos(phi))
    assert eye[0] > 0.99 and abs(eye[1]) < 1e-9
    grid = config['layers']['grid']
    assert grid['layerId'] == 'foxglove.Grid' and grid['frameId'] == FRAME_ID


def test_plots_name_existing_fields(layout):
    plots = {k: v for k, v in layout['configById'].items() if k.startswith('Plot!')}
    torques, moments = [], []
    for config in plots.values():
        assert PLOT_KEYS <= set(config)
        assert config['xAxisVal'] == 'timestamp' and config['legendDisplay'] in ('left', 'top')
        assert len(config['paths']) <= 6
        for p in config['paths']:
            assert p['enabled'] and p['timestampMethod'] in ('receiveTime', 'headerStamp')
            assert re.search(r'\[(N|N m)\]$', p['label']), p['label']
            m = re.fullmatch(r'/(\w+)\.effort\[(\d+)\]', p['value'])
            if m and m.group(1) == JOINT_TORQUES:
                torques.append(int(m.group(2)))
                assert TORQUE_NAMES[int(m.group(2))] in p['label']
            elif m and m.group(1) == JOINT_MOMENTS:
                moments.append(int(m.group(2)))
                name = MOMENT_NAMES[int(m.group(2))]
                assert name.endswith('_x') and p['label'].startswith(name[:-2])
    assert sorted(torques) == list(range(8))                  # T1..T8, each once
    assert {MOMENT_NAMES[i] for i in moments} >= {'ankle_x', 'knee_x', 'hip_x', 'lumbar_x'}


def test_stroke_table_and_topics_exist_in_an_output_bag(layout, tmp_path):
    from ergorow_ros.bag import BagReader
    from ergorow_ros.offline.process import process_bag
    from ergorow_ros.offline.synth_bag import write_synth_bag
    from ergorow_ros.synth import SynthConfig, synthesize

    bag = write_synth_bag(synthesize(SynthConfig(strokes=2, seed=2)), tmp_path / 'in')
    summary = process_bag(bag, tmp_path / 'out', progress=False, rerun=False)
    topics = set(BagReader(summary.bag).topics)
    configs = layout['configById']
    assert configs['Table!strokes']['topicPath'].startswith(f'/{STROKES}.status')
    assert configs['RawMessages!strokes']['topicPath'] == f'/{STROKES}'
    used = {p['value'].split('.')[0] for c in configs.values() for p in c.get('paths', ())}
    used |= {c['topicPath'].split('.')[0] for c in configs.values() if 'topicPath' in c}
    used |= set(configs['3D!rower']['topics'])
    assert used <= topics, used - topics
