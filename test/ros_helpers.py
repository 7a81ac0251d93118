"""ROS test helpers: synthetic sensor messages, the offline reference, subprocess handling.

The offline reference is :class:`Pipeline` fed one message at a time, in the order the node
receives them (stamp order here), then popped once: the same object the node wraps, with
none of the node's queueing, chunking, timers or middleware.
"""

from collections.abc import Iterable
from contextlib import contextmanager
import gc
import itertools
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import NamedTuple

import numpy as np
import rclpy

from ergorow_ros.bag import RELIABLE, BagReader
from ergorow_ros.msgs import convert
from ergorow_ros.msgs.recording import open_recording
from ergorow_ros.stream.pipeline import Pipeline, PipelineConfig
from ergorow_ros.stream.results import Results
from ergorow_ros.synth import SynthConfig, synthesize
from ergorow_ros.topics import HANDLE_WRENCH, JOINT_STATES, SEAT_WRENCH, STRETCHER_WRENCH

BIN = Path(sys.executable).parent
_RUNS = itertools.count()
TOPIC = {'joint_states': JOINT_STATES, 'handle': HANDLE_WRENCH, 'seat': SEAT_WRENCH,
         'stretcher': STRETCHER_WRENCH}


class Event(NamedTuple):
    """One input message: stream key, header stamp (ns), fields for the message."""

    stream: str
    stamp_ns: int
    names_or_frame: object
    values: np.ndarray

    def message(self):
        if self.stream == 'joint_states':
            return convert.joint_state(self.stamp_ns, self.names_or_frame, self.values)
        if self.stream == 'stretcher':  # values: force and torque
            return convert.wrench(self.stamp_ns, self.values[:3], self.names_or_frame,
                                  self.values[3:])
        return convert.wrench(self.stamp_ns, self.values, frame_id=self.names_or_frame)

    def data(self) -> bytes:
        return convert.encode(self.message())


def scenario_events(strokes=1, duration_s=None, seed=0, drop_height=True) -> list[Event]:
    """Scenario A at 100 Hz kinematics and 500 Hz forces, in stamp order.

    ``drop_height`` removes the measured ``handle_height`` column, so the node's
    ``input.handle_height_m`` (0.17 m, scenario A) closes the arm reconstruction.
    """
    s = synthesize(SynthConfig(scenario='A', strokes=strokes, seed=seed))
    names = list(s.joint_names)
    cols = [k for k, n in enumerate(names) if not (drop_height and n == 'handle_height')]
    names = tuple(names[k] for k in cols)
    events = [Event('joint_states', int(t), names, s.joint_position[k, cols])
              for k, t in enumerate(s.joint_stamp_ns)]
    events += [Event('handle', int(t), 'ergometer', np.array([0.0, fy, fz]))
               for t, fy, fz in zip(s.handle_stamp_ns, s.handle_fy, s.handle_fz)]
    events += [Event('seat', int(t), 'ergometer', np.array([0.0, 0.0, fz]))
               for t, fz in zip(s.seat_stamp_ns, s.seat_fz)]
    events.sort(key=lambda e: (e.stamp_ns, e.stream))
    if duration_s is not None:
        end = events[0].stamp_ns + round(duration_s * 1e9)
        events = [e for e in events if e.stamp_ns <= end]
    return events


def push(pipe: Pipeline, event: Event) -> None:
    """Push one event the way a message of it reaches the pipeline."""
    if event.stream == 'joint_states':
        pipe.push_joint_state(event.stamp_ns, event.names_or_frame, event.values)
    elif event.stream == 'handle':
        pipe.push_handle(event.stamp_ns, event.names_or_frame, event.values)
    elif event.stream == 'stretcher':
        pipe.push_stretcher(event.stamp_ns, event.names_or_frame, event.values[:3],
                            event.values[3:])
    else:
        pipe.push_seat(event.stamp_ns, event.names_or_frame, event.values)


def offline(events: Iterable[Event], config: PipelineConfig, params=None) -> Results:
    """Reference results: every event pushed singly, in order, then one pop (no flush)."""
    pipe = Pipeline(config, params)
    for event in events:
        push(pipe, event)
    return pipe.pop()


def write_input_bag(path, events: Iterable[Event], qos=RELIABLE) -> None:
    """An input bag as the node would record it; log time = header stamp."""
    with open_recording(path, input_qos=dict.fromkeys(TOPIC.values(), (qos,))) as bag:
        for event in events:
            bag.write('/' + TOPIC[event.stream], event.data(), event.stamp_ns)


def events_from_bag(path, namespace='') -> list[Event]:
    """The input messages of a bag, decoded, in log-time order."""
    streams = {f'{namespace}/{topic}': key for key, topic in TOPIC.items()}
    out = []
    for topic, msgtype, _, data in BagReader(path).messages(topics=list(streams)):
        msg = convert.decode(data, msgtype)
        stream = streams[topic]
        if stream == 'joint_states':
            stamp, names, position = convert.joint_state_fields(msg)
            out.append(Event(stream, stamp, names, position))
        elif stream == 'stretcher':
            stamp, frame, force = convert.wrench_fields(msg)
            out.append(Event(stream, stamp, frame, np.r_[force, convert.wrench_torque(msg)]))
        else:
            stamp, frame, force = convert.wrench_fields(msg)
            out.append(Event(stream, stamp, frame, force))
    return out


@contextmanager
def localhost_domain(monkeypatch):
    """A context on discovery within this machine and a domain of this test, which
    subprocesses started meanwhile inherit; yields (context, list of processes to clean up).

    Discovery is the session's (conftest.py: the loopback-only profile, ``SYSTEM_DEFAULT``),
    else ``LOCALHOST``.

    The domain is ``ROS_DOMAIN_ID`` when set (the one a shared machine gives this test run);
    otherwise a new one per call, so no participant of an earlier test is discovered.
    """
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'SYSTEM_DEFAULT':
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', os.environ.get('ROS_DOMAIN_ID')
                       or str(10 + (os.getpid() + next(_RUNS)) % 90))
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(BIN.parent))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    procs = []
    try:
        yield ctx, procs
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=10)
        rclpy.try_shutdown(context=ctx)
        gc.collect()  # the test's nodes, so that their participant leaves a shared domain


def start(procs, cmd):
    """Start ``cmd`` (stdout and stderr in one pipe) and register it for clean-up."""
    procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT))
    return procs[-1]


def stop(proc, sig, timeout_s=20.0):
    """Send ``sig``, wait for the exit (kill on timeout); return the process output."""
    proc.send_signal(sig)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.stdout.read().decode()


def spin_until(executor, done, what, timeout_s=30.0, procs=()):
    """Spin until ``done()``; fail on the deadline or if one of ``procs`` has exited."""
    deadline = time.monotonic() + timeout_s
    while not done():
        dead = [p for p in procs if p.poll() is not None]
        assert not dead, dead[0].stdout.read().decode()
        assert time.monotonic() < deadline, \
            f'timed out waiting for {what() if callable(what) else what}'
        executor.spin_once(timeout_sec=0.02)
