"""Hosts on one Linux machine: network namespaces joined by a bridge, for testing softfd across machines (issue #18).

Each host is a network namespace with one veth interface into a bridge that lives in a namespace of its
own (the machine's own network is not touched). A process started under ``host.prefix`` (``ip netns
exec NAME``) sees only its host's interface, so DDS between hosts goes over the bridge as it would
over a switch. With ``block_multicast`` the bridge forwards no multicast (snooping off, no flooding to
any port), as on the institutional networks where DDS's default discovery fails; the shipped unicast
profile (`unicast_profile`) is then what makes hosts find each other.

Fast DDS also has a shared-memory transport, which works across namespaces on one machine (they share
/dev/shm): the profiles written here use UDPv4 alone, so nothing takes that shortcut.

Needs root (CAP_NET_ADMIN) and ``ip`` (iproute2); `unavailable` says why not where it cannot run.
No netem here (the kernel lacks it): a lossy, late link is `softfd_sim.network_link`'s relay.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

FASTDDS_NS = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'


@dataclass(frozen=True)
class Host:
    name: str        # the network namespace
    address: str     # its IPv4 address on the bridge

    @property
    def prefix(self) -> list[str]:
        """The argv prefix that runs a command on this host."""
        return ['ip', 'netns', 'exec', self.name]

    def net_inode(self) -> int:
        """The namespace's inode: a process runs on this host iff /proc/PID/ns/net has it."""
        return os.stat(f'/run/netns/{self.name}').st_ino


def _ip(*args: str) -> None:
    result = subprocess.run(['ip', *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)}: {result.stderr.strip()}')


def unavailable() -> str | None:
    """None if network namespaces can be made here, else the reason."""
    if shutil.which('ip') is None:
        return 'iproute2 (ip) is not installed'
    if os.geteuid() != 0:
        return 'creating network namespaces needs root'
    probe = f'softfd_probe_{os.getpid()}'
    try:
        _ip('netns', 'add', probe)
    except RuntimeError as exc:
        return f'cannot create a network namespace: {exc}'
    _ip('netns', 'delete', probe)
    return None


class Network:
    """``with Network(['robot', 'monitor', 'recorder']) as net:`` hosts in ``net.hosts``, gone after the block."""

    def __init__(self, names: list[str], block_multicast: bool = False):
        if len(set(names)) != len(names) or not 0 < len(names) < 250:
            raise ValueError(f'host names must be distinct, 1 to 249 of them, got {names!r}')
        tag = os.getpid() % 100000
        self.hub = f'sfd{tag}_hub'
        subnet = f'10.{100 + tag % 100}.{tag // 100 % 250}'        # another per process: parallel runs never meet
        self.hosts = {n: Host(f'sfd{tag}_{n}', f'{subnet}.{k + 1}') for k, n in enumerate(names)}
        self.block_multicast = block_multicast
        self._veths = [f'sfv{tag}_{k}' for k in range(len(names))]

    def __enter__(self) -> 'Network':
        try:
            _ip('netns', 'add', self.hub)
            _ip('-n', self.hub, 'link', 'add', 'br0', 'type', 'bridge')
            if self.block_multicast:
                _ip('-n', self.hub, 'link', 'set', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
            _ip('-n', self.hub, 'link', 'set', 'br0', 'up')
            for veth, host in zip(self._veths, self.hosts.values()):
                _ip('netns', 'add', host.name)
                _ip('link', 'add', veth, 'type', 'veth', 'peer', 'name', 'eth0', 'netns', host.name)
                _ip('link', 'set', veth, 'netns', self.hub)
                _ip('-n', self.hub, 'link', 'set', veth, 'master', 'br0')
                if self.block_multicast:
                    _ip('netns', 'exec', self.hub, 'bridge', 'link', 'set', 'dev', veth, 'mcast_flood', 'off')
                _ip('-n', self.hub, 'link', 'set', veth, 'up')
                _ip('-n', host.name, 'addr', 'add', f'{host.address}/24', 'dev', 'eth0')
                _ip('-n', host.name, 'link', 'set', 'eth0', 'up')
                _ip('-n', host.name, 'link', 'set', 'lo', 'up')
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Delete every namespace (their veths go with them); quiet about the ones that were never made."""
        for name in [h.name for h in self.hosts.values()] + [self.hub]:
            subprocess.run(['ip', 'netns', 'delete', name], capture_output=True)

    def unicast_profile(self, template: Path, out: Path, peers: bool = True) -> Path:
        """``template`` (a Fast DDS profile like config/fastdds_unicast.xml) with its initial peers replaced by
        these hosts' addresses; with ``peers`` False, without initial peers (discovery by multicast alone)."""
        ET.register_namespace('', FASTDDS_NS)
        tree = ET.parse(template)
        tag = lambda name: f'{{{FASTDDS_NS}}}{name}'   # noqa: E731
        parents = [b for b in tree.getroot().iter(tag('builtin')) if b.find(tag('initialPeersList')) is not None]
        if len(parents) != 1:
            raise ValueError(f'{template}: expected one initialPeersList, found {len(parents)}')
        peers_list = parents[0].find(tag('initialPeersList'))
        if not peers:                   # no list at all: Fast DDS's default, the multicast announcement
            parents[0].remove(peers_list)
        else:
            for child in list(peers_list):
                peers_list.remove(child)
            for host in self.hosts.values():
                locator = ET.SubElement(ET.SubElement(peers_list, tag('locator')), tag('udpv4'))
                ET.SubElement(locator, tag('address')).text = host.address
        tree.write(out, encoding='UTF-8', xml_declaration=True)
        return out


def scenario_command(net: Network, runner: str, placement: dict[str, str], scenario_exe: str, scenario: Path,
                     output: Path) -> list[str]:
    """The argv that runs the ``scenario`` runner on host ``runner`` with each node of ``placement`` ({node: host})
    started on its host (``--prefix``); the nodes it does not name run beside the runner."""
    argv = [*net.hosts[runner].prefix, scenario_exe, str(scenario), '--output', str(output)]
    for node, host in placement.items():
        argv += ['--prefix', f'{node}=' + ' '.join(net.hosts[host].prefix)]
    return argv


def dds_environment(profile: Path) -> dict[str, str]:
    """The environment variables that make ROS 2 Jazzy's Fast DDS use ``profile`` (and later Fast DDS 3 too)."""
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile), 'FASTDDS_DEFAULT_PROFILES_FILE': str(profile),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}
