"""Bad paths and bad bags at the command line (issue 13 item 7): one line, a documented code.

``ergorow process``, ``report`` and ``info`` run through :func:`ergorow_ros.cli.main`, as the
console script calls it; each case checks the exit code of docs/cli.md (0 ok, 1 partial
with the problems listed, 2 unusable), that stderr holds exactly the expected lines and no
traceback, and what was (not) written.
"""

import os
from pathlib import Path
import sys

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from ergorow_ros.bag import BagReader, BagWriter
from ergorow_ros.cli import main
from ergorow_ros.msgs.recording import open_recording

sys.path.insert(0, str(Path(__file__).parent))
from ros_helpers import TOPIC, scenario_events, write_input_bag

ROOT = Path(__file__).resolve().parents[1]
QUICK = ['-q', '--no-rerun', '--marker-rate', '0']


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """A valid bag, one of joint states only, and ones with a topic of another type."""
    root = tmp_path_factory.mktemp('bags')
    events = scenario_events(duration_s=2.0)
    write_input_bag(root / 'good', events)
    write_input_bag(root / 'joints_only', [e for e in events if e.stream == 'joint_states'])
    for name, wrong in (('string_joints', 'joint_states'), ('string_seat', 'seat')):
        with BagWriter(root / name) as bag:
            for stream, topic in TOPIC.items():
                if stream != 'stretcher':
                    bag.add_topic('/' + topic, 'std_msgs/msg/String' if stream == wrong
                                  else 'sensor_msgs/msg/JointState' if stream == 'joint_states'
                                  else 'geometry_msgs/msg/WrenchStamped')
            for e in events:
                data = (serialize_message(String(data='not a sample')) if e.stream == wrong
                        else e.data())
                bag.write('/' + TOPIC[e.stream], data, e.stamp_ns)
    with open_recording(root / 'empty'):
        pass
    return root


def run(capsys, *argv):
    """(exit code, stderr lines) of ``ergorow argv``."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert 'Traceback' not in err
    return code, [line for line in err.splitlines() if line.strip()]


def test_a_complete_run_exits_0_without_warnings(bags, tmp_path, capsys):
    code, err = run(capsys, 'process', bags / 'good', '-o', tmp_path / 'out', *QUICK)
    assert (code, err) == (0, [])
    assert BagReader(tmp_path / 'out' / 'good').message_count > 0


@pytest.mark.parametrize('where', ['file', 'proc', 'input', 'inside_input'])
def test_an_output_path_that_cannot_hold_the_outputs_is_refused(bags, tmp_path, capsys, where):
    target = {'file': tmp_path / 'a_file', 'proc': Path('/proc/ergorow_out'),
              'input': bags / 'good', 'inside_input': bags / 'good' / 'out'}[where]
    (tmp_path / 'a_file').write_text('keep me')
    before = sorted(p.name for p in (bags / 'good').iterdir())
    code, err = run(capsys, 'process', bags / 'good', '-o', target, *QUICK)
    reason = {'file': 'it is a file, not a directory', 'proc': 'No such file or directory',
              'input': 'it is the input bag', 'inside_input': 'it is the input bag'}[where]
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f'ergorow process: error: cannot write {target}: {reason}')
    assert sorted(p.name for p in (bags / 'good').iterdir()) == before  # input untouched
    assert (tmp_path / 'a_file').read_text() == 'keep me'


@pytest.mark.skipif(os.geteuid() == 0, reason='root writes into read-only directories')
def test_a_read_only_output_directory_is_refused(bags, tmp_path, capsys):
    locked = tmp_path / 'locked'
    locked.mkdir(mode=0o555)
    code, err = run(capsys, 'process', bags / 'good', '-o', locked / 'out', *QUICK)
    assert code == 2 and err == [f'ergorow process: error: cannot write {locked / "out"}: '
                                 'Permission denied']


def test_joint_states_of_another_type_are_unusable_in_one_line(bags, tmp_path, capsys):
    code, err = run(capsys, 'process', bags / 'string_joints', '-o', tmp_path / 'out', *QUICK)
    assert code == 2 and err == [
        f"ergorow process: error: {bags / 'string_joints'}: /joint_states is "
        'std_msgs/msg/String, not sensor_msgs/msg/JointState; nothing to compute']
    assert not (tmp_path / 'out').exists()


def test_a_wrench_topic_of_another_type_is_left_out_and_said(bags, tmp_path, capsys):
    code, err = run(capsys, 'process', bags / 'string_seat', '-o', tmp_path / 'out', *QUICK)
    assert code == 1
    assert err == ['ergorow process: warning: /seat/wrench is std_msgs/msg/String, not '
                   'geometry_msgs/msg/WrenchStamped: not used, not copied',
                   'ergorow process: warning: no accepted seat forces: the torques that '
                   'need them are NaN']
    out = BagReader(tmp_path / 'out' / 'string_seat')
    assert out.topics['/seat/wrench'].message_count == 0
    assert out.topics['/joint_torques'].message_count > 0


def test_joint_states_only_give_a_warning_and_code_1(bags, tmp_path, capsys):
    code, err = run(capsys, 'process', bags / 'joints_only', '-o', tmp_path / 'out', *QUICK)
    assert code == 1 and err == ['ergorow process: warning: no accepted handle or seat '
                                 'forces: the torques that need them are NaN']


def test_info_on_a_bag_without_messages_gives_a_zero_duration(bags, capsys):
    assert main(['info', str(bags / 'empty')]) == 0
    out = capsys.readouterr().out
    assert 'Duration:          0.000000000s' in out and '-9223372036' not in out
    assert 'Start:             - (no messages)' in out


def test_report_leaves_out_unusable_bags_with_code_1_and_refuses_bad_outputs(
        bags, tmp_path, capsys):
    code, err = run(capsys, 'report', ROOT / 'bags' / 'scenario_a', bags / 'string_joints',
                    '-o', tmp_path / 'report', '-q')
    assert code == 1 and err == [
        f"ergorow report: warning: {bags / 'string_joints'}: /joint_states is "
        'std_msgs/msg/String, not sensor_msgs/msg/JointState; nothing to compute, left out']
    assert (tmp_path / 'report' / 'index.html').is_file()
    code, err = run(capsys, 'report', bags / 'string_joints', '-o', tmp_path / 'none', '-q')
    assert code == 2 and err[-1].startswith('ergorow report: error: bags must contain')
    code, err = run(capsys, 'report', ROOT / 'bags' / 'scenario_a', '-o',
                    ROOT / 'bags' / 'scenario_a', '-q')
    assert code == 2 and len(err) == 1 and 'it is the input bag' in err[0]
