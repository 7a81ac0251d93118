"""The package installs the way colcon's ament_python build installs it, with its data files."""

from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

ROOT = Path(__file__).resolve().parents[1]


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'ergorow_ros'
    assert root.find('export').findtext('build_type') == 'ament_python'
    deps = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'diagnostic_msgs',
            'python3-numpy'} <= deps
    assert (ROOT / 'resource' / 'ergorow_ros').exists()


def test_setup_install_layout_matches_a_jazzy_workspace(tmp_path):
    """``setup.py egg_info build install`` as colcon runs it, into an install prefix."""
    src = tmp_path / 'src'
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'out', '*.egg-info', '__pycache__', '.pytest_cache', 'build'))
    build = tmp_path / 'build'
    build.mkdir()
    prefix = tmp_path / 'install' / 'ergorow_ros'
    subprocess.run(
        [sys.executable, 'setup.py', '-q', 'egg_info', '--egg-base', str(build), 'build',
         '--build-base', str(build), 'install', '--prefix', str(prefix),
         '--single-version-externally-managed', '--record', str(build / 'install.log')],
        cwd=src, check=True, capture_output=True, timeout=120)
    share = prefix / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'ergorow_ros').exists()
    assert (share / 'ergorow_ros' / 'package.xml').exists()
    configs = {p.name for p in (share / 'ergorow_ros' / 'config').iterdir()}
    assert {p.name for p in (ROOT / 'config').iterdir()} == configs  # the DDS profile too
    bags = share / 'ergorow_ros' / 'bags' / 'scenario_a'
    assert (bags / 'metadata.yaml').exists() and list(bags.glob('*.mcap'))
    # ros2 run looks for executables in lib/<package>
    assert (prefix / 'lib' / 'ergorow_ros' / 'ergorow_node').exists()
    assert (prefix / 'lib' / 'ergorow_ros' / 'ergorow').exists()
    site = next(prefix.glob('lib/python3*/site-packages'))
    assert (site / 'ergorow_ros' / 'model' / 'dynamics.py').exists()
    assert not (site / 'test').exists()
