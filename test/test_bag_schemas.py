"""ros2msg schema text and RIHS01 hashes against rosbag2's own test, rosbags and the JSON files."""

from pathlib import Path
import re
import sys

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ergorow_ros.bag import schemas
from ergorow_ros.bag.schemas import message_definition, type_hash
from ergorow_ros.errors import ParameterError

TYPES = [
    'sensor_msgs/msg/JointState',
    'geometry_msgs/msg/WrenchStamped',
    'diagnostic_msgs/msg/DiagnosticArray',
    'rosgraph_msgs/msg/Clock',
    'std_msgs/msg/Float64MultiArray',
]


def sections(text):
    return re.findall(r'^MSG: (\S+)$', text, flags=re.MULTILINE)


def installed_msg(msgtype):
    pkg, _, typ = msgtype.split('/')
    return (Path(sys.prefix) / 'share' / pkg / 'msg' / f'{typ}.msg').read_text()


def test_joint_state_sections_and_verbatim_root():
    text = message_definition('sensor_msgs/msg/JointState')
    assert sections(text) == ['std_msgs/Header', 'builtin_interfaces/Time']
    root = installed_msg('sensor_msgs/msg/JointState')
    assert text.startswith(root + '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n')
    assert '# This is a message that holds data' in text  # comments are kept
    header = installed_msg('std_msgs/msg/Header')
    time = installed_msg('builtin_interfaces/msg/Time')
    assert text == (root + '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' + header
                    + '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n' + time)


def test_wrench_stamped_sections_depth_first_sorted():
    text = message_definition('geometry_msgs/msg/WrenchStamped')
    # sorted deps of WrenchStamped: geometry_msgs/Wrench < std_msgs/Header; Wrench pulls
    # Vector3 in before Header is visited; Time comes with Header.
    assert sections(text) == ['geometry_msgs/Wrench', 'geometry_msgs/Vector3',
                              'std_msgs/Header', 'builtin_interfaces/Time']


def test_matches_rosbag2_reference_test(tmp_path, monkeypatch):
    # rosbag2_py/test/test_message_definitions.py::test_..._can_find_msg_deps, with the
    # two files of rosbag2_test_msgdefs copied verbatim.
    msg_dir = tmp_path / 'share' / 'rosbag2_test_msgdefs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'ComplexMsg.msg').write_text('rosbag2_test_msgdefs/BasicMsg b\n')
    (msg_dir / 'BasicMsg.msg').write_text('float32 c\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    assert message_definition('rosbag2_test_msgdefs/ComplexMsg') == (
        'rosbag2_test_msgdefs/BasicMsg b\n'
        '\n'
        '================================================================================\n'
        'MSG: rosbag2_test_msgdefs/BasicMsg\n'
        'float32 c\n'
    )


def test_unqualified_and_shared_dependencies_visited_once(tmp_path, monkeypatch):
    msg_dir = tmp_path / 'share' / 'demo_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Top.msg').write_text('# Inner is local\nInner[] a\nOther b  # tail\n'
                                     'uint8 K=3\nstring[<=4] s\n')
    (msg_dir / 'Inner.msg').write_text('Other x\n')
    (msg_dir / 'Other.msg').write_text('float64[3] v\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    text = message_definition('demo_msgs/msg/Top')
    assert sections(text) == ['demo_msgs/Inner', 'demo_msgs/Other']


@pytest.mark.parametrize('msgtype', TYPES)
def test_hash_recomputed_by_rosbags_from_our_text(msgtype):
    typestore = get_typestore(Stores.EMPTY)
    typestore.register(get_types_from_msg(message_definition(msgtype), msgtype))
    assert typestore.hash_rihs01(msgtype) == type_hash(msgtype)
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    assert jazzy.hash_rihs01(msgtype) == type_hash(msgtype)


def test_known_hash_prefixes():
    assert type_hash('sensor_msgs/msg/JointState').startswith('RIHS01_a13ee3a3')
    assert type_hash('geometry_msgs/msg/WrenchStamped').startswith('RIHS01_8dc3deaf')
    assert type_hash('sensor_msgs/JointState') == type_hash('sensor_msgs/msg/JointState')


def test_prefix_falls_back_to_sys_prefix(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    assert schemas.share_prefixes() == [Path(sys.prefix)]
    monkeypatch.setenv('AMENT_PREFIX_PATH', '/nonexistent/a:/nonexistent/b')
    assert schemas.share_prefixes()[-1] == Path(sys.prefix)
    message_definition.cache_clear()
    schemas._msg_text.cache_clear()
    assert sections(message_definition('rosgraph_msgs/msg/Clock')) == ['builtin_interfaces/Time']


@pytest.mark.parametrize('bad', ['nope_msgs/msg/Nothing', 'sensor_msgs/msg/NoSuchType'])
def test_unknown_type_is_a_clear_error(bad):
    with pytest.raises(ParameterError, match=r'msgtype has no interface file .*got'):
        message_definition(bad)
    with pytest.raises(ParameterError, match='msgtype has no interface file'):
        type_hash(bad)


@pytest.mark.parametrize('bad', ['JointState', 'sensor_msgs/srv/X/Y', '', 'a b/msg/C'])
def test_malformed_type_name(bad):
    with pytest.raises(ParameterError, match="must look like 'pkg/msg/Type'"):
        message_definition(bad)
