"""softfd across machines (issue #18), with real network separation: each "host" a Linux network namespace on a
bridge that forwards no multicast (an institutional network), DDS over UDPv4 only (no shared memory across
namespaces), discovery by the shipped unicast profile (softfd_monitor/config/fastdds_unicast.xml).

1. Without the profile's peers the hosts do not find each other; with it they do: the network is real and the
   profile is what makes it work.
2. The quick demo's fault scenario on three hosts (robot: fem_sim; monitoring: mocap_state, fd_monitor and a
   lossy link in front of mocap_state; recorder: excitation, record and the runner): every node runs in its
   host's namespace, the fault is detected, no false alarm, and the bag recorded on the third host is
   complete (every end_effector sample mocap_state could publish, every command).

Skipped where namespaces cannot be made (no root, no iproute2), with the reason."""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from softfd_monitor.netns_hosts import Network, dds_environment, scenario_command, unavailable

REASON = unavailable()
pytestmark = [pytest.mark.skipif(REASON is not None, reason=f'multi-host tests: {REASON}'), pytest.mark.slow]
SHIPPED = Path(__file__).parents[1] / 'config' / 'fastdds_unicast.xml'

TALK = '''
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node(sys.argv[1])
end = time.monotonic() + float(sys.argv[2])
if sys.argv[1] == 'talker':
    pub = node.create_publisher(String, 'chatter', 10)
    while time.monotonic() < end:
        pub.publish(String(data='hello'))
        rclpy.spin_once(node, timeout_sec=0.1)
else:
    got = []
    node.create_subscription(String, 'chatter', got.append, 10)
    while time.monotonic() < end and len(got) < 3:
        rclpy.spin_once(node, timeout_sec=0.1)
    print('received', len(got))
    sys.exit(0 if len(got) >= 3 else 1)
'''


def talk(net: Network, env: dict, listen_for: float) -> bool:
    """A talker on host a and a listener on host b: did the listener get 3 messages within ``listen_for`` s?"""
    talker = subprocess.Popen([*net.hosts['a'].prefix, sys.executable, '-c', TALK, 'talker', str(listen_for + 5)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        listener = subprocess.run([*net.hosts['b'].prefix, sys.executable, '-c', TALK, 'listener', str(listen_for)], env=env,
                                  capture_output=True, text=True, timeout=listen_for + 60)
    finally:
        talker.kill()
        talker.wait()
    return listener.returncode == 0


def test_hosts_find_each_other_through_the_unicast_profile_and_only_through_it(tmp_path):
    with Network(['a', 'b'], block_multicast=True) as net:
        base = {**os.environ}
        base.pop('ROS_STATIC_PEERS', None)
        no_peers = net.unicast_profile(SHIPPED, tmp_path / 'no_peers.xml', peers=False)
        assert not talk(net, {**base, **dds_environment(no_peers)}, 8.0)      # multicast blocked: no discovery
        assert not talk(net, {**base, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, 8.0)   # nor with ROS's default
        profile = net.unicast_profile(SHIPPED, tmp_path / 'profile.xml')
        assert talk(net, {**base, **dds_environment(profile)}, 30.0)


def net_namespace(pid: int) -> int | None:
    try:
        return os.stat(f'/proc/{pid}/ns/net').st_ino
    except OSError:
        return None


def running(executables: dict[str, str], root: int) -> dict[str, int]:
    """{node: its process's network namespace inode} for the processes descended from ``root`` whose command
    line runs the executable (only its descendants: the same executables may run elsewhere on the machine,
    a demo beside the suite)."""
    parent, argvs = {}, {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f'/proc/{entry}/stat').read_text()
            argvs[int(entry)] = Path(f'/proc/{entry}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        parent[int(entry)] = int(stat[stat.rindex(')') + 2:].split()[1])      # the field after the state
    out = {}
    for pid, argv in argvs.items():
        ancestor = pid
        while ancestor not in (root, 0, 1) and ancestor in parent:
            ancestor = parent[ancestor]
        if ancestor != root:
            continue
        for node, exe in executables.items():
            if exe.encode() in argv[:2]:
                inode = net_namespace(pid)
                if inode is not None:
                    out[node] = inode
    return out


def bag_stamps(bag: Path) -> dict[str, np.ndarray]:
    from rosbags.rosbag2 import Reader
    from softfd_identify.bag_types import make_typestore
    store, out = make_typestore(), {}
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            stamp = store.deserialize_cdr(raw, connection.msgtype).header.stamp
            out.setdefault(connection.topic.lstrip('/'), []).append(stamp.sec + 1e-9 * stamp.nanosec)
    return {k: np.array(v) for k, v in out.items()}


def test_a_fault_scenario_across_three_hosts_with_a_lossy_link(quick_demo, installed, tmp_path):
    out, returncode, _, _ = quick_demo
    assert returncode == 0
    doc = yaml.safe_load((out / 'scenarios' / 'fault_segment_stuck.yaml').read_text())
    drop = 0.01
    doc.update(record=['actuator_cmd', 'end_effector'],
               links=[{'topic': 'mocap/markers', 'to': 'mocap_state', 'drop_rate': drop, 'delay': 0.015,
                       'jitter': 0.01, 'seed': 5}])
    path, folder = tmp_path / 'across_hosts.yaml', tmp_path / 'run'
    path.write_text(yaml.safe_dump(doc))
    hosts = {'fem_sim': 'robot', 'link_relay': 'monitor', 'mocap_state': 'monitor', 'fd_monitor': 'monitor',
             'excitation': 'recorder', 'record': 'recorder'}
    executables = {node: str(installed('softfd_sim' if node in ('fem_sim', 'link_relay') else
                                       'softfd_identify' if node in ('excitation', 'record') else 'softfd_monitor', node))
                   for node in hosts}
    with Network(['robot', 'monitor', 'recorder'], block_multicast=True) as net:
        env = {**os.environ, **dds_environment(net.unicast_profile(SHIPPED, tmp_path / 'profile.xml'))}
        argv = scenario_command(net, 'recorder', {n: hosts[n] for n in ('fem_sim', 'mocap_state', 'fd_monitor')},
                                str(installed('softfd_monitor', 'scenario')), path, folder)
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        seen, deadline = {}, time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline and len(seen) < len(hosts):
            seen.update(running(executables, proc.pid))
            time.sleep(0.5)
        stdout, stderr = proc.communicate(timeout=900)
        inodes = {name: host.net_inode() for name, host in net.hosts.items()}
    assert proc.returncode == 0, stdout[-3000:] + stderr[-3000:]
    assert seen == {node: inodes[host] for node, host in hosts.items()}        # each node on its own host
    result = json.loads((folder / 'result.json').read_text())
    (fault,) = result['faults']
    assert fault['onset'] < fault['detected_at'] < fault['onset'] + 5.0 and result['false_alarms'] == []
    (link,) = result['links']
    assert link['sent'] > 0.9 * doc['duration'] * 100 and 0 < link['dropped'] < 3 * drop * link['sent']
    # what the link dropped is what mocap_state and fd_monitor counted missing (a drop after the last
    # delivered frame is no gap yet)
    for node in ('mocap_state', 'fd_monitor'):
        assert link['dropped'] - 2 <= result['samples_lost'][node] <= link['dropped'], (node, result, link)
    # the bag on the recorder host: one end_effector per delivered marker frame, no command missing
    stamps = bag_stamps(folder / 'bag')
    assert abs(len(stamps['end_effector']) - link['delivered']) <= 2
    assert np.all(np.diff(stamps['end_effector']) > 0) and np.all(np.diff(stamps['actuator_cmd']) > 0)
    gaps = np.round(np.diff(stamps['end_effector']) / 0.01).astype(int) - 1          # frames missing between two
    assert gaps.sum() == result['samples_lost']['mocap_state']
    # every command excitation published (on the ticks of the sim clock; it says how many when it stops; the
    # last one or two, published as the run ends, may be in flight when the recorder stops)
    published = int(re.search(r'\]: (\d+) commands published', (folder / 'excitation.log').read_text()).group(1))
    assert published - 2 <= len(stamps['actuator_cmd']) <= published and stamps['actuator_cmd'][0] <= 0.02
