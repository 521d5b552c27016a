"""Where each node's CPU goes: py-spy on every process of one HIL graph, while it runs.

    python bench/profile_nodes.py [SECONDS=20] [CONFIG=direct] [RATE_HZ=200]

CONFIG is one of bench_hil_cpu's (``direct``, ``can virtual``, ``can udp_multicast``).  The
graph is bench_hil_cpu's, started the same way; once its start-up is over, ``py-spy record``
(non-blocking, 400 samples/s, idle threads left out) samples each process for SECONDS.  For each
process it prints its busiest functions: *inclusive* is the share of the process's busy samples
with the function anywhere on the stack, *self* with it on top.  A C call (rclpy's take and
deserialization, a publish) counts for the Python frame that made it (py-spy's ``--native``,
which would show the C frames, recorded nothing on this project's VM).  Needs py-spy
(``pip install py-spy``, not a dependency of the package) and root.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
import re
import shutil
import subprocess
import sys
import tempfile

from bench_hil_cpu import CLIENT, graph, report
from common import in_own_netns, ROOT

#: py-spy's frame: ``name (path:line)``; grouped by name and file.
FRAME = re.compile(r'^(?P<name>.*?) \((?P<file>[^:()]+)(?::\d+)?\)$')
TOP = 14


def where(frame: str) -> str:
    """A frame without its line: ``function (package/module.py)``."""
    m = FRAME.match(frame.strip())
    if not m:
        return frame.strip()
    path = m['file']
    for root in (str(ROOT) + '/', 'site-packages/'):
        if root in path:
            path = path.split(root, 1)[1]
    return f'{m["name"]} ({path})'


def digest(raw: Path) -> tuple[int, Counter[str], Counter[str]]:
    """Busy samples, and the samples by function: inclusive and self."""
    total, inclusive, own = 0, Counter[str](), Counter[str]()
    for line in raw.read_text(encoding='utf-8', errors='replace').splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        frames = [where(f) for f in stack.split(';')]
        frames = [f for f in frames if not f.startswith(('process ', 'thread '))]
        if not frames:
            continue
        total += n
        own[frames[-1]] += n
        for f in set(frames):
            inclusive[f] += n
    return total, inclusive, own


def main() -> int:
    args = sys.argv[1:]
    seconds = float(args[0]) if args else 20.0
    config = args[1] if len(args) > 1 else 'direct'
    rate = float(args[2]) if len(args) > 2 else 200.0
    spy = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
    if not Path(spy).exists():
        print('profile_nodes: needs py-spy: pip install py-spy')
        return 2
    from rbla_ros.nodes.common import prepare_environment

    if config.endswith('udp_multicast'):
        outside = in_own_netns('profile_nodes')
        if outside is not None:
            return outside
    prepare_environment()
    out = Path(tempfile.mkdtemp(prefix='profile_'))
    spies: dict[str, tuple[subprocess.Popen[bytes], Path]] = {}

    def start(pids: dict[str, int]) -> None:
        for name, pid in pids.items():
            if name == CLIENT:
                continue
            raw = out / (re.sub(r'\W+', '_', name) + '.txt')
            cmd = [spy, 'record', '--pid', str(pid), '--duration', f'{seconds:g}',
                   '--rate', '400', '--format', 'raw', '--nonblocking', '--subprocesses',
                   '--output', str(raw)]
            spies[name] = (subprocess.Popen(cmd, stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL), raw)

    figures = graph(config, rate, out, seconds, on_start=start)
    report(config, rate, figures)
    samples = max(int(figures['samples']), 1)  # type: ignore[call-overload]
    cpu: dict[str, float] = figures['cpu']  # type: ignore[assignment]
    for name, (proc, raw) in spies.items():
        proc.wait(60)
        if not raw.exists():
            print(f'\n{name}: py-spy wrote nothing')
            continue
        total, inclusive, own = digest(raw)
        us = 1e6 * cpu[name] / samples
        print(f'\n{name}: {us:.0f} us of CPU a sample; {total} busy stacks')
        print(f'    {"inclusive":>9} {"self":>6}  function')
        for func, n in inclusive.most_common(TOP):
            print(f'    {100 * n / total:8.1f}% {100 * own[func] / total:5.1f}%  {func}')
        tops = [f for f, _ in own.most_common(6) if f not in dict(inclusive.most_common(TOP))]
        for func in tops:
            print(f'    {100 * inclusive[func] / total:8.1f}% {100 * own[func] / total:5.1f}%'
                  f'  {func}')
    print(f'\n(raw stacks in {out})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
