"""The loopback-only Fast DDS profile (config/fastdds_localhost.xml, issue 13 item 9).

A real ``ergorow_node`` process with the profile opens its sockets on 127.0.0.1 only (read
from ``/proc/<pid>/net/udp*`` through the inodes of its file descriptors) and still talks to
this process: its ``/diagnostics`` arrive here and it matches a publisher from here. The same
node with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (rmw_fastrtps then adds a UDPv4
transport of its own) opens one on another address, which shows that the check sees it.
"""

from collections.abc import Iterable
import os
from pathlib import Path
import signal
import socket
import struct
import sys

from diagnostic_msgs.msg import DiagnosticArray
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

sys.path.insert(0, str(Path(__file__).parent))
from conftest import LOOPBACK_PROFILE
from ros_helpers import BIN, localhost_domain, spin_until, start, stop

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(not Path('/proc/self/net/udp').exists(), reason='needs /proc'),
              pytest.mark.skipif(os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
                                 != str(LOOPBACK_PROFILE),
                                 reason='the session runs another Fast DDS profile')]


def udp_sockets(pid: int) -> dict[str, str]:
    """Local address per inode of the UDP sockets (IPv4 and IPv6) process ``pid`` holds."""
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            link = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:  # closed meanwhile
            continue
        if link.startswith('socket:['):
            inodes.add(link[len('socket:['):-1])
    out = {}
    for table, family in (('udp', socket.AF_INET), ('udp6', socket.AF_INET6)):
        path = Path(f'/proc/{pid}/net/{table}')
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            raw = bytes.fromhex(fields[1].split(':')[0])
            words = struct.unpack(f'<{len(raw) // 4}I', raw)  # /proc prints host-order words
            out[fields[9]] = socket.inet_ntop(family, struct.pack(f'>{len(words)}I', *words))
    return out


def udp_addresses(pid: int, since: Iterable[str] = ()) -> set[str]:
    """Local addresses of the UDP sockets of ``pid`` but those whose inodes are ``since``."""
    old = set(since)
    return {address for inode, address in udp_sockets(pid).items() if inode not in old}


def start_node(procs):
    return start(procs, [str(BIN / 'ergorow_node'), '--ros-args', '-p',
                         'diagnostics.period_s:=0.2'])


def talk(ctx, procs, before):
    """Wait until the node's /diagnostics reach this process and it matches our publisher;
    the UDP addresses of this process's participant meanwhile: the sockets opened since
    ``before`` (inodes), not those earlier tests' participants of this process still hold."""
    probe = rclpy.create_node('probe', context=ctx)
    got = []
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    probe.create_subscription(DiagnosticArray, '/diagnostics', got.append, qos)
    pub = probe.create_publisher(JointState, '/joint_states', qos)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe)
    spin_until(ex, lambda: got and pub.get_subscription_count() == 1, 'the node talking',
               procs=procs)
    mine = udp_addresses(os.getpid(), since=before)
    ex.shutdown()
    probe.destroy_node()
    return mine


def test_a_node_with_the_profile_listens_on_loopback_only_and_talks(monkeypatch):
    before = udp_sockets(os.getpid())
    with localhost_domain(monkeypatch) as (ctx, procs):
        assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SYSTEM_DEFAULT'
        node = start_node(procs)
        mine = talk(ctx, procs, before)
        addresses = udp_addresses(node.pid)
        log = stop(node, signal.SIGINT)
        assert node.returncode == 0, log
    assert addresses and addresses <= {'127.0.0.1'}, addresses
    assert mine and mine <= {'127.0.0.1'}, mine  # this process's participant too


def test_without_system_default_rmw_adds_a_transport_beyond_loopback(monkeypatch):
    """Why the profile goes with SYSTEM_DEFAULT: the control that the check can fail."""
    with localhost_domain(monkeypatch) as (_, procs):
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        node = start_node(procs)
        out = node.stdout.readline()  # the node's start-up line: its participant exists
        addresses = udp_addresses(node.pid)
        stop(node, signal.SIGINT)
    assert b'lag' in out and addresses - {'127.0.0.1'}, (out, addresses)
