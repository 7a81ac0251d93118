"""SIGINT during start-up (issue 13 item 8): a quiet exit with code 130, no traceback.

Each command runs as a real subprocess. The signal is sent once a library the command
imports at start-up is mapped into the process (read from ``/proc/<pid>/maps``), so it lands
in the middle of the imports: before the fix that printed a KeyboardInterrupt traceback.
Code 130 (128 + SIGINT) can only come from the start-up path: a node that has started
turns SIGINT into a stop request (ergorow_ros/ros/signals.py) and exits 0 (test_node.py),
``ergorow process`` would not be done yet either.
"""

from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from ros_helpers import BIN

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path('/proc/self/maps').exists(), reason='needs /proc')


def interrupt_while_loading(cmd, library, timeout_s=60.0):
    """Start ``cmd``, send SIGINT as soon as ``library`` is mapped; (code, stderr)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    maps = Path(f'/proc/{proc.pid}/maps')
    deadline = time.monotonic() + timeout_s
    try:
        while library not in maps.read_text():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, f'{library} never loaded'
            time.sleep(0.001)
        proc.send_signal(signal.SIGINT)
        return proc.wait(timeout=timeout_s), proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize(('cmd', 'library'), [
    ([str(BIN / 'ergorow'), 'process', str(ROOT / 'bags' / 'scenario_a'), '-o', '{tmp}'],
     '_multiarray_umath'),
    ([str(BIN / 'ergorow'), 'node'], '_rclpy_pybind11'),
    ([str(BIN / 'ergorow_node')], '_rclpy_pybind11'),
], ids=['ergorow process', 'ergorow node', 'ergorow_node'])
def test_sigint_during_imports_exits_quietly_with_130(cmd, library, tmp_path):
    code, stderr = interrupt_while_loading([a.format(tmp=tmp_path) for a in cmd], library)
    assert code == 130, stderr
    assert 'Traceback' not in stderr and 'KeyboardInterrupt' not in stderr, stderr


def test_a_stop_signal_is_a_request_and_the_context_stays_valid(monkeypatch):
    """The programs' own handling (ergorow_ros/ros/signals.py): SIGINT and SIGTERM set the
    request and raise nothing; rclpy's context is not shut down behind the main thread's back
    (its handlers did that from a thread of their own while the nodes were being destroyed:
    a SIGSEGV after the shutdown summary in CI). A second signal gets the previous handler."""
    import faulthandler
    import os

    import rclpy

    from ergorow_ros.ros.signals import ros_session

    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    before = signal.getsignal(signal.SIGINT)
    with ros_session([]) as stop:
        assert not stop.requested
        assert faulthandler.is_enabled()  # a crash in C would print the Python stacks
        os.kill(os.getpid(), signal.SIGTERM)
        deadline = time.monotonic() + 0.5  # rclpy's handler shut the context down within ms
        while time.monotonic() < deadline:
            assert rclpy.ok()
            time.sleep(0.01)
        assert stop.requested and stop.signum == signal.SIGTERM
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.signum == signal.SIGTERM  # the first signal is the one said
        with pytest.raises(KeyboardInterrupt):  # SIGINT's first: the handler that was there
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
    assert not rclpy.ok() and signal.getsignal(signal.SIGINT) is before


def test_an_interrupt_a_library_turned_into_its_own_error_still_exits_130():
    """Under load the SIGINT of the test above landed in numpy's C initialisation, which
    reported it as ``ImportError: PyCapsule_Import could not import module "datetime"``
    (exit 1 with a traceback). The entry points remember the SIGINT and exit with 130; the
    same error without a SIGINT still propagates."""
    import os

    from ergorow_ros import cli

    def interrupted_import():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        except KeyboardInterrupt:
            raise ImportError('PyCapsule_Import could not import module "datetime"') from None
        return 0

    def failing_import():
        raise ImportError('PyCapsule_Import could not import module "datetime"')

    before = signal.getsignal(signal.SIGINT)
    assert cli._run(interrupted_import) == cli.INTERRUPTED
    with pytest.raises(ImportError):
        cli._run(failing_import)
    assert signal.getsignal(signal.SIGINT) is before
