"""A two-host test bed on one machine: network namespaces "robot" and "laptop" joined by a veth.

Each namespace has exactly two interfaces, ``lo`` and its end of the veth pair (IPv4 only:
IPv6 is switched off inside the namespaces), and no route beyond the veth's own /24, so a
process started in it (:meth:`TwoHostBed.popen`, ``ip netns exec``) can reach nothing but its
own loopback and the other end of the veth. Names carry a tag unique to the run, so parallel
runs never share a namespace or an interface.

Bounded in time, and removed even when the test is killed: :meth:`TwoHostBed.__enter__`
starts a detached reaper (its own session, so it outlives a killed test process) that, once
the process that made the bed is gone (checked every second) or after ``lifetime_s``, kills
whatever still runs in the two namespaces and deletes them; :meth:`TwoHostBed.__exit__` does
the same at once (processes started here first, by pid) and stops the reaper. Should the
reaper be killed too (a whole container or cgroup killed), the namespace names carry their
expiry time and the next bed made on the machine removes expired ones first
(:func:`remove_expired`). Needs root (``CAP_NET_ADMIN``): :func:`unavailable_reason` says why
a bed cannot be made here.

:func:`audit_sockets` lists every IP socket of a process (from ``/proc/<pid>/fd`` and
``/proc/<pid>/net/*``, which show the process's own network namespace) and says which ones
use an address outside loopback and the veth's subnet.
"""

from __future__ import annotations

import contextlib
import dataclasses
import ipaddress
import json
import math
import os
import re
import secrets
import shutil
import signal
import subprocess
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

#: The veth's subnet: the robot's end is .1, the laptop's .2 (private; only inside the bed).
SUBNET = ipaddress.IPv4Network('10.217.0.0/24')
ROBOT_ADDRESS = '10.217.0.1'
LAPTOP_ADDRESS = '10.217.0.2'
#: Multicast group range; DDS participant discovery (SPDP) uses 239.255.0.1 (SUBNET mode).
MULTICAST = ipaddress.IPv4Network('224.0.0.0/4')
SPDP_GROUP = '239.255.0.1'
IP_TIMEOUT_S = 10.0
#: A bed's namespaces expire this long after its reaper's time limit (the reaper removes them
#: first; :func:`remove_expired` is for beds whose reaper was killed too) [s].
EXPIRY_MARGIN_S = 60.0
#: ``twsbr-<role>-<tag>-<expiry, Unix time [s]>``.
NETNS_NAME = re.compile(r'^twsbr-(?:robot|laptop)-[0-9a-f]+-(\d+)$')


@dataclasses.dataclass(frozen=True)
class Host:
    """One side of the bed: its namespace, its end of the veth and that end's address."""

    role: str  # 'robot' | 'laptop'
    netns: str
    ifname: str
    address: str


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check,
                          timeout=IP_TIMEOUT_S)


def _cleanup_command(netns: str) -> str:
    """Shell: kill every process in ``netns``, then delete it (no error if it is gone)."""
    return (f'for p in $(ip netns pids {netns} 2>/dev/null); do kill -KILL $p; done; '
            f'ip netns del {netns} 2>/dev/null')


def remove_expired(now: float | None = None) -> list[str]:
    """Delete the bed namespaces past their expiry (their reaper died); returns their names."""
    now = time.time() if now is None else now
    listed = _ip('netns', 'list', check=False).stdout.split('\n')
    names = [line.split()[0] for line in listed if line.strip()]
    expired = [n for n in names if (m := NETNS_NAME.match(n)) and int(m.group(1)) < now]
    for name in expired:
        subprocess.run(['sh', '-c', _cleanup_command(name)], capture_output=True, timeout=30.0)
    return expired


#: Commands the bed runs -> the Debian package that has them (.ci/run installs them).
TOOLS = {'ip': 'iproute2', 'sysctl': 'procps', 'taskset': 'util-linux'}


def missing_tools() -> list[str]:
    """``command (package)`` of each command of :data:`TOOLS` that is not on PATH."""
    return [f'{cmd} ({pkg})' for cmd, pkg in TOOLS.items() if shutil.which(cmd) is None]


def unavailable_reason() -> str | None:
    """Why no bed can be made on this machine (None: it can), in one line."""
    if missing := missing_tools():
        return f'not installed: {", ".join(missing)}'
    if os.geteuid() != 0:
        return 'network namespaces need root (CAP_NET_ADMIN)'
    name = f'twsbr-probe-{secrets.token_hex(3)}'
    made = _ip('netns', 'add', name, check=False)
    if made.returncode != 0:
        return f'cannot create a network namespace: {made.stderr.strip()}'
    _ip('netns', 'del', name, check=False)
    return None


class TwoHostBed:
    """``with TwoHostBed() as bed:`` two namespaces joined by a veth, removed on exit.

    Args:
        lifetime_s: the reaper removes everything after this long, whatever happens.
        multicast: whether the veth carries multicast (off: discovery must do without it).
    """

    def __init__(self, lifetime_s: float = 300.0, multicast: bool = True) -> None:
        tag = secrets.token_hex(3)
        self.tag = tag
        self.lifetime_s = lifetime_s
        self.multicast = multicast
        expiry = math.ceil(time.time() + lifetime_s + EXPIRY_MARGIN_S)
        self.robot = Host('robot', f'twsbr-robot-{tag}-{expiry}', f'twr{tag}', ROBOT_ADDRESS)
        self.laptop = Host('laptop', f'twsbr-laptop-{tag}-{expiry}', f'twl{tag}', LAPTOP_ADDRESS)
        self.processes: list[subprocess.Popen[Any]] = []
        self._reaper: subprocess.Popen[bytes] | None = None

    @property
    def hosts(self) -> tuple[Host, Host]:
        return self.robot, self.laptop

    # ----------------------------------------------------------------------------------
    def __enter__(self) -> TwoHostBed:
        try:
            self._create()
        except BaseException:
            self._remove()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._remove()

    def _cleanup_script(self) -> str:
        return '; '.join(_cleanup_command(h.netns) for h in self.hosts) + '; true'

    def _create(self) -> None:
        remove_expired()
        # The reaper first, so even a half-made bed goes away. It waits for the end of the
        # time limit or of this process (a killed test leaves no real-time process behind).
        wait = (f'end=$(( $(date +%s) + {math.ceil(self.lifetime_s)} )); '
                f'while [ "$(date +%s)" -lt "$end" ] && kill -0 {os.getpid()} 2>/dev/null; '
                'do sleep 1; done')
        self._reaper = subprocess.Popen(
            ['sh', '-c', f'{wait}; {self._cleanup_script()}'],
            start_new_session=True, stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        for h in self.hosts:
            _ip('netns', 'add', h.netns)
        _ip('link', 'add', self.robot.ifname, 'type', 'veth', 'peer', 'name', self.laptop.ifname)
        for h in self.hosts:
            _ip('link', 'set', h.ifname, 'netns', h.netns)
            self._sysctl(h, 'net.ipv6.conf.all.disable_ipv6=1')
            self._sysctl(h, 'net.ipv6.conf.default.disable_ipv6=1')
            _ip('-n', h.netns, 'link', 'set', 'lo', 'up')
            _ip('-n', h.netns, 'addr', 'add', f'{h.address}/{SUBNET.prefixlen}', 'dev', h.ifname)
            if not self.multicast:
                _ip('-n', h.netns, 'link', 'set', h.ifname, 'multicast', 'off')
            _ip('-n', h.netns, 'link', 'set', h.ifname, 'up')

    def _sysctl(self, host: Host, setting: str) -> None:
        subprocess.run(['ip', 'netns', 'exec', host.netns, 'sysctl', '-q', '-w', setting],
                       check=True, capture_output=True, timeout=IP_TIMEOUT_S)

    def _remove(self) -> None:
        for p in self.processes:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
        for p in self.processes:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=10.0)
        subprocess.run(['sh', '-c', self._cleanup_script()], capture_output=True,
                       timeout=30.0)
        if self._reaper is not None and self._reaper.poll() is None:
            os.killpg(self._reaper.pid, signal.SIGKILL)
            self._reaper.wait()

    # ----------------------------------------------------------------------------------
    def popen(self, host: Host, cmd: Sequence[str], **kwargs: Any) -> subprocess.Popen[Any]:
        """Start ``cmd`` inside ``host``'s namespace (same pid: ``ip netns exec`` execs it).

        Keyword arguments go to :class:`subprocess.Popen`; the process is killed on exit.
        """
        proc = subprocess.Popen(['ip', 'netns', 'exec', host.netns, *cmd], **kwargs)
        self.processes.append(proc)
        return proc

    def set_link(self, up: bool) -> None:
        """Bring the veth up or down (the robot's end; the laptop's loses its carrier)."""
        _ip('-n', self.robot.netns, 'link', 'set', self.robot.ifname, 'up' if up else 'down')

    def link_is_up(self) -> bool:
        out = _ip('-n', self.laptop.netns, '-j', 'link', 'show', self.laptop.ifname).stdout
        return 'LOWER_UP' in json.loads(out)[0]['flags']

    def interfaces(self, host: Host) -> dict[str, list[str]]:
        """Interface name -> its addresses, inside ``host``'s namespace."""
        data = json.loads(_ip('-n', host.netns, '-j', 'addr', 'show').stdout)
        return {i['ifname']: [a['local'] for a in i.get('addr_info', [])] for i in data}

    def multicast_groups(self, host: Host) -> dict[str, list[str]]:
        """Interface name -> IPv4 multicast groups joined on it, inside ``host``'s namespace."""
        data = json.loads(_ip('-n', host.netns, '-j', 'maddr', 'show').stdout)
        return {i['ifname']: [m['address'] for m in i.get('maddr', []) if m.get('family') == 'inet']
                for i in data}

    def netns_inode(self, host: Host) -> int:
        return os.stat(Path('/run/netns') / host.netns).st_ino


# --------------------------------------------------------------------------------------
# Socket audit.
@dataclasses.dataclass(frozen=True)
class Socket:
    """One IP socket of a process: protocol, local and remote (address, port)."""

    proto: str  # tcp | udp | raw (+ '6')
    local: tuple[str, int]
    remote: tuple[str, int]


def _hex_address(text: str) -> tuple[str, int]:
    """``0100007F:1F90`` (``/proc/net`` notation, host byte order) -> ('127.0.0.1', 8080)."""
    addr, port = text.split(':')
    raw = bytes.fromhex(addr)
    if len(raw) == 4:
        ip = ipaddress.IPv4Address(raw[::-1])
    else:  # four host-order 32-bit words
        ip = ipaddress.IPv6Address(b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
    return str(ip), int(port, 16)


def parse_proc_net(text: str, proto: str) -> dict[int, Socket]:
    """Sockets of one ``/proc/<pid>/net/<proto>`` table, keyed by inode."""
    out: dict[int, Socket] = {}
    for line in text.splitlines()[1:]:
        fields = line.split()
        if len(fields) < 10:
            continue
        out[int(fields[9])] = Socket(proto, _hex_address(fields[1]), _hex_address(fields[2]))
    return out


def socket_inodes(pid: int) -> set[int]:
    """Inodes of the sockets process ``pid`` holds open."""
    inodes = set()
    fd_dir = Path(f'/proc/{pid}/fd')
    for fd in fd_dir.iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith('socket:['):
                inodes.add(int(target[8:-1]))
    return inodes


def process_sockets(pid: int) -> list[Socket]:
    """Every TCP / UDP / raw socket (IPv4 and IPv6) process ``pid`` holds open."""
    mine = socket_inodes(pid)
    found: list[Socket] = []
    for proto in ('tcp', 'udp', 'raw', 'tcp6', 'udp6', 'raw6'):
        with contextlib.suppress(OSError):
            table = parse_proc_net(Path(f'/proc/{pid}/net/{proto}').read_text(), proto)
            found.extend(s for inode, s in table.items() if inode in mine)
    return found


def allowed_address(address: str, subnet: ipaddress.IPv4Network = SUBNET) -> bool:
    """Unspecified (unbound / unconnected), loopback, the veth's subnet, or a multicast group."""
    ip = ipaddress.ip_address(address)
    if ip.version == 6:
        return ip.is_unspecified or ip.is_loopback
    return ip.is_unspecified or ip.is_loopback or ip in subnet or ip in MULTICAST


def audit_sockets(pids: Iterable[int]) -> tuple[int, list[str]]:
    """(number of sockets seen, one line per socket with a forbidden address)."""
    seen = 0
    bad: list[str] = []
    for pid in pids:
        with contextlib.suppress(OSError):
            for s in process_sockets(pid):
                seen += 1
                for side, (addr, port) in (('local', s.local), ('remote', s.remote)):
                    if not allowed_address(addr):
                        bad.append(f'pid {pid}: {s.proto} {side} {addr}:{port}')
    return seen, bad


def netns_inode_of(pid: int) -> int:
    """Inode of the network namespace process ``pid`` lives in."""
    return os.stat(f'/proc/{pid}/ns/net').st_ino


def wait_for(predicate: Any, timeout: float, period: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())
