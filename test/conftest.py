"""Test-session environment: DDS on the loopback interface only (config/fastdds_localhost.xml).

Every participant a test creates, in this process or in the subprocesses it starts (they
inherit the environment), loads the Fast DDS profile that binds shared memory and UDPv4 on
127.0.0.1 and discovers peers on 127.0.0.1 only. Jazzy's Fast DDS 2.14 reads
``FASTRTPS_DEFAULT_PROFILES_FILE`` (``FASTDDS_DEFAULT_PROFILES_FILE`` is set too, the name
Fast DDS 3 reads). The discovery range is ``SYSTEM_DEFAULT`` so that rmw_fastrtps keeps the
profile's transports and peers: with ``LOCALHOST`` it adds a UDPv4 transport of its own on
every interface (docs/node.md, "Loopback only"). Tests that need no discovery at all still
set ``OFF`` for their own contexts. A session started with another profile file keeps it.
"""

import os
from pathlib import Path

import pytest

LOOPBACK_PROFILE = Path(__file__).resolve().parents[1] / 'config' / 'fastdds_localhost.xml'

if os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(LOOPBACK_PROFILE)) == str(
        LOOPBACK_PROFILE):
    os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(LOOPBACK_PROFILE)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'


@pytest.fixture
def context(monkeypatch):
    """A private rclpy context with discovery OFF (nodes in this process only)."""
    import rclpy

    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def domain(monkeypatch):
    """(context, processes) on this machine's loopback (``ros_helpers.localhost_domain``)."""
    from ros_helpers import localhost_domain

    with localhost_domain(monkeypatch) as ctx_and_procs:
        yield ctx_and_procs
