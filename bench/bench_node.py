"""CPU, losses, stalls and latency of ``ergorow_node`` for 1 to 8 ergometers (run by hand).

Run: ``.venv/bin/python -m bench.bench_node [--ergometers 1,2,4,8] [--hosting both]
[--seconds 30] [--relay-seconds 15] [--domain 80] [--write]``.

Every ergometer is simulated by one sensor publisher process for all of them (``--sensors``
below): 200 Hz joint states and 1 kHz handle and seat wrenches per ergometer, under
``/erg1``, ``/erg2``, ..., each sample stamped with its scheduled instant on the wall clock
(a late loop publishes late with the scheduled stamps, as a sensor driver would), raw CDR
patched from templates, best effort. The publisher starts once every publisher has a
subscriber, runs ``--seconds`` and reports what it sent.

* Baseline, same run: a bare rclpy relay (``--relay`` below: the three input topics of one
  ergometer subscribed raw on the default executor, every message republished) against the
  publisher of one ergometer; its CPU per wall second is the yardstick of the node's.
* Targets: the nodes with recording on and default parameters otherwise (best-effort
  inputs, depth 1000, 20 ms steps), hosted either one process per ergometer
  (``ergorow_node -r __ns:=/ergK``) or all in one (``ergorow node --ergometers
  erg1,...``), for each count of ``--ergometers``.

Per configuration: CPU of every node process (and of the publisher) over the publishing
window from /proc, per ergometer; messages lost (sent minus recorded in the node's bag,
and ``lost_in_transport`` from sequence numbers in the node's last ``/diagnostics``);
stalled rows (``stalled_outputs`` there); latency = the ``joint_torques`` log time in the
node's bag (its clock when it published) minus the sample stamp, p50 and p99 (the 60 ms
estimator lag included). Discovery LOCALHOST on ``--domain``.
"""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import argparse
from collections.abc import Sequence
from datetime import date
import json
from pathlib import Path
import signal
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]
TOPICS = ('joint_states', 'handle/wrench', 'seat/wrench')
os.environ.setdefault('AMENT_PREFIX_PATH', str(BIN.parent))


def namespaces(count: int) -> list[str]:
    return [f'/erg{k + 1}' for k in range(count)]


# ------------------------------------------------------------------ the sensor publisher

def templates(seconds: float, seed: int) -> dict[str, list[bytes]]:
    """CDR messages of one ergometer for ``seconds`` (looped), stamps patched at send time."""
    from ergorow_ros.msgs import convert
    from ergorow_ros.synth import SynthConfig, synthesize

    s = synthesize(SynthConfig(strokes=int(min(seconds, 60.0) / 2.3) + 2, kin_rate_hz=200.0,
                               handle_rate_hz=1000.0, seat_rate_hz=1000.0, jitter=0.0,
                               seed=seed))
    return {'joint_states': [convert.encode(convert.joint_state(1, s.joint_names, x))
                             for x in s.joint_position],
            'handle/wrench': [convert.encode(convert.wrench(1, [0.0, fy, fz]))
                              for fy, fz in zip(s.handle_fy, s.handle_fz, strict=True)],
            'seat/wrench': [convert.encode(convert.wrench(1, [0.0, 0.0, fz]))
                            for fz in s.seat_fz]}


def sensors_main(count: int, seconds: float, wait_s: float = 60.0) -> None:
    """The publisher process: prints START, publishes for ``seconds``, prints the counts."""
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ergorow_ros.ros.signals import ros_session

    with ros_session():  # the driver's SIGINT: no traceback while END is printed
        node = rclpy.create_node('bench_sensors')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        pubs = {(ns, t): node.create_publisher(
            JointState if t == 'joint_states' else WrenchStamped, f'{ns}/{t}', qos)
            for ns in namespaces(count) for t in TOPICS}
        shared = templates(seconds, 0)  # every ergometer rows the same session
        data = {ns: shared for ns in namespaces(count)}
        deadline = time.monotonic() + wait_s
        while not all(p.get_subscription_count() for p in pubs.values()):
            if time.monotonic() > deadline:
                print('TIMEOUT', flush=True)
                return
            time.sleep(0.05)
        time.sleep(0.5)  # let discovery settle on both sides
        sent = {f'{ns}/{t}': 0 for ns, t in pubs}
        stamp = struct.Struct('<iI')
        t0, wall0 = time.monotonic(), time.time_ns()
        wall0 -= wall0 % 1_000_000
        print(f'START {wall0}', flush=True)
        n_ms = int(seconds * 1000)
        for ms in range(n_ms):
            delay = t0 + ms * 1e-3 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            t_ns = wall0 + ms * 1_000_000
            header = stamp.pack(t_ns // 1_000_000_000, t_ns % 1_000_000_000)
            topics = TOPICS if ms % 5 == 0 else TOPICS[1:]
            for ns in data:
                for topic in topics:
                    seq = data[ns][topic]
                    raw = seq[(ms // 5 if topic == 'joint_states' else ms) % len(seq)]
                    pubs[(ns, topic)].publish(raw[:4] + header + raw[12:])
                    sent[f'{ns}/{topic}'] += 1
        print('END ' + json.dumps({'sent': sent, 'late_s': time.monotonic() - t0 - seconds}),
              flush=True)
        node.destroy_node()


# ------------------------------------------------------------------ the bare relay baseline

def relay_main() -> None:
    """The baseline: every input message of /erg1 republished raw, default executor."""
    from geometry_msgs.msg import WrenchStamped
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ergorow_ros.ros.signals import ros_session, spin

    with ros_session() as stop:  # SIGINT from the driver: a clean stop, as the node's
        node = rclpy.create_node('bench_relay', namespace='/erg1')
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic in TOPICS:
            msgtype = JointState if topic == 'joint_states' else WrenchStamped
            pub = node.create_publisher(msgtype, f'relayed/{topic}', 10)
            node.create_subscription(msgtype, topic, pub.publish, qos, raw=True)
        try:
            spin([node], stop)
        finally:
            node.destroy_node()


# ------------------------------------------------------------------ the driver

def cpu_s(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def stop(proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def publish(count: int, seconds: float, targets: list[subprocess.Popen]) -> dict:
    """Run the publisher until it ends; CPU seconds per process over its window."""
    sensors = subprocess.Popen([sys.executable, '-m', 'bench.bench_node', '--sensors',
                                str(count), '--seconds', str(seconds)], cwd=ROOT,
                               stdout=subprocess.PIPE, text=True)
    try:
        line = sensors.stdout.readline()
        if not line.startswith('START'):
            raise RuntimeError(f'the publisher did not start ({line.strip()!r}); are the '
                               'targets up?')
        procs = [sensors, *targets]
        cpu0, wall0 = [cpu_s(p.pid) for p in procs], time.monotonic()
        end = sensors.stdout.readline()
        wall = time.monotonic() - wall0
        cpu = [(cpu_s(p.pid) - c) / wall for p, c in zip(procs, cpu0, strict=True)]
        summary = json.loads(end.split(' ', 1)[1])
    finally:
        stop(sensors)
    return {'publisher_cpu': cpu[0], 'target_cpu': cpu[1:], **summary}


def relay_baseline(seconds: float) -> float:
    """CPU (cores) of the bare relay for one ergometer."""
    relay = subprocess.Popen([sys.executable, '-m', 'bench.bench_node', '--relay'], cwd=ROOT)
    try:
        return publish(1, seconds, [relay])['target_cpu'][0]
    finally:
        stop(relay)


def start_nodes(count: int, hosting: str, out: Path,
                params: Sequence[str] = ()) -> list[subprocess.Popen]:
    node = str(BIN / 'ergorow_node')
    common = ['-p', f'record.path:={out}', *(a for p in params for a in ('-p', p))]
    if hosting == 'shared':
        ergometers = ','.join(ns.strip('/') for ns in namespaces(count))
        return [subprocess.Popen([node, '--ergometers', ergometers, '--ros-args', *common],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    return [subprocess.Popen([node, '--ros-args', '-r', f'__ns:={ns}', *common],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for ns in namespaces(count)]


def read_bag(bag: Path, ns: str) -> dict:
    """Recorded inputs, latency (ms) and the last diagnostics of one node's bag."""
    from ergorow_ros.bag import BagReader
    from ergorow_ros.msgs import cdr, convert

    reader = BagReader(bag)
    counts = {t: info.message_count for t, info in reader.topics.items()}
    torques = list(reader.messages(topics=[f'{ns}/joint_torques']))
    stamps = cdr.decode_joint_states([m.data for m in torques]).stamp_ns
    latency = (np.array([m.log_time_ns for m in torques]) - stamps) * 1e-6
    last = list(reader.messages(topics=['/diagnostics']))[-1]
    streams = {}
    for status in convert.decode(last.data, last.msgtype).status:
        values = {kv.key: kv.value for kv in status.values}
        if 'lost_in_transport' in values:
            streams[status.name.rsplit(': ', 1)[1]] = values
    return {'recorded': {t: counts.get(f'{ns}/{t}', 0) for t in TOPICS},
            'latency_ms': latency, 'diagnostics': streams,
            'rows': counts.get(f'{ns}/kinematics/filtered', 0),
            'torque_rows': counts.get(f'{ns}/joint_torques', 0)}


def configuration(count: int, hosting: str, seconds: float,
                  params: Sequence[str] = ()) -> dict:
    """One run: nodes up (``params``: extra ``name:=value`` parameters), publish, stop
    the nodes, read their bags."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        nodes = start_nodes(count, hosting, out, params)
        try:
            run = publish(count, seconds, nodes)
            time.sleep(2.5)  # the last steps, then one more /diagnostics
        finally:
            for node in nodes:
                stop(node)
        bags = {ns: next(out.glob(f"ergorow_{ns.strip('/')}_*")) for ns in namespaces(count)}
        per = {ns: read_bag(bag, ns) for ns, bag in bags.items()}
    lost = sum(run['sent'][f'{ns}/{t}'] - p['recorded'][t] for ns, p in per.items()
               for t in TOPICS)
    transport = sum(int(v.get('lost_in_transport', 0)) for p in per.values()
                    for v in p['diagnostics'].values())
    stalled = sum(int(v.get('stalled_outputs', 0)) for p in per.values()
                  for v in p['diagnostics'].values())
    latency = np.concatenate([p['latency_ms'] for p in per.values()])
    sent = sum(run['sent'].values())
    return {'count': count, 'hosting': hosting, 'cpu_per_ergometer': sum(run['target_cpu'])
            / count, 'node_cpu': run['target_cpu'], 'publisher_cpu': run['publisher_cpu'],
            'sent': sent, 'lost': lost, 'lost_in_transport': transport, 'stalled': stalled,
            'p50': float(np.percentile(latency, 50)), 'p99': float(np.percentile(latency, 99)),
            'late_s': run['late_s'], 'rows': sum(p['rows'] for p in per.values()),
            'torque_rows': sum(p['torque_rows'] for p in per.values())}


def report(relay: list[float], runs: list[dict], seconds: float, loads: list[str],
           params: Sequence[str] = ()) -> str:
    from bench.common import machine

    lines = [f'Machine: {machine()}', f'load: {loads[0]} at start, {loads[-1]} at end',
             f"node parameters: {' '.join(params) if params else 'the defaults'}",
             f'bare rclpy relay, 1 ergometer (2200 msg/s in and out): '
             f"{', '.join(f'{c:.2f}' for c in relay)} core",
             f'{seconds:.0f} s per configuration; recording on; latency = publish - stamp, '
             'the 60 ms lag included',
             '| ergometers | hosting | node CPU per ergometer | / relay | publisher CPU | '
             'messages sent | lost (bag / transport) | stalled rows | latency p50 | p99 |',
             '|---|---|---|---|---|---|---|---|---|---|']
    base = float(np.mean(relay))
    for r in runs:
        hosting = 'one process' if r['hosting'] == 'shared' else 'process each'
        lines.append(
            f"| {r['count']} | {hosting} | {r['cpu_per_ergometer']:.3f} core | "
            f"{r['cpu_per_ergometer'] / base:.2f} | {r['publisher_cpu']:.2f} core | "
            f"{r['sent']} | {r['lost']} / {r['lost_in_transport']} | {r['stalled']} | "
            f"{r['p50']:.1f} ms | {r['p99']:.1f} ms |")
    late = max(r['late_s'] for r in runs)
    lines.append(f'publisher behind schedule at its end by at most {late * 1e3:.0f} ms')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--ergometers', default='1,2,4,8', help='counts to run, e.g. 1,8')
    parser.add_argument('--hosting', choices=('both', 'process', 'shared'), default='both',
                        help='one process per ergometer, one for all, or both')
    parser.add_argument('--seconds', type=float, default=30.0, help='publishing per run')
    parser.add_argument('--relay-seconds', type=float, default=15.0)
    parser.add_argument('--domain', type=int, default=80, help='ROS_DOMAIN_ID of the run')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a node parameter for every run, e.g. estimator.mode:=fixed '
                        '(repeatable)')
    parser.add_argument('--write', action='store_true',
                        help='append the table to docs/benchmarks.md')
    parser.add_argument('--sensors', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--relay', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.sensors:
        sensors_main(args.sensors, args.seconds)
        return
    if args.relay:
        relay_main()
        return
    os.environ['ROS_DOMAIN_ID'] = str(args.domain)
    from bench.common import load

    loads = [load()]
    print(loads[0], flush=True)
    relay = [relay_baseline(args.relay_seconds)]
    runs = []
    hostings = ('process', 'shared') if args.hosting == 'both' else (args.hosting,)
    for count in (int(c) for c in args.ergometers.split(',')):
        for hosting in hostings:
            if count == 1 and hosting == 'shared' and args.hosting == 'both':
                continue  # one ergometer: the same thing
            runs.append(configuration(count, hosting, args.seconds, args.param))
            print(json.dumps({k: v for k, v in runs[-1].items()}), flush=True)
            loads.append(load())
    relay.append(relay_baseline(args.relay_seconds))
    loads.append(load())
    text = report(relay, runs, args.seconds, loads, args.param)
    print(text)
    if args.write:
        command = ' '.join(['.venv/bin/python -m bench.bench_node', *sys.argv[1:]]).replace(
            ' --write', '')
        with open(ROOT / 'docs' / 'benchmarks.md', 'a') as f:
            f.write(f'\nCommand: `{command}`  \nDate: {date.today()}\n\n{text}\n')


if __name__ == '__main__':
    main()
