"""Where the test suite's time goes: its phases, the background runs, the longest tests.

    python bench/suite_timeline.py [PYTEST_ARGS ...]     run the suite (default: test) and show it
    python bench/suite_timeline.py --read FILE           show a timeline written before

It runs ``.venv/bin/python -m pytest -q -p no:cacheprovider`` in this checkout, with
bench/timeline_plugin.py logging each test's start and end (JSON lines, kept in a file it
names).  It prints:

* the core phase: from the first test to the last test under test/core, and the runs that
  start with the session beside it (test/conftest.py's ``Background``: the lock-step runs and
  mypy), each with its end;
* the node phase: from the first test under test/nodes to the end, one test at a time;
* the longest tests of each phase.

The suite's own rule runs the node tests one at a time on an otherwise idle machine, so the
node phase cannot be shorter than the sum of its tests.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]
LONGEST = 12


def run(args: list[str]) -> Path:
    """The suite with the plugin; the timeline's path."""
    timeline = Path(tempfile.mkdtemp(prefix='rbla_timeline_')) / 'timeline.jsonl'
    env = dict(os.environ, RBLA_TIMELINE=str(timeline), PYTHONPATH=os.pathsep.join(
        [str(ROOT / 'bench'), *[p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep)
                                if p]]))
    done = subprocess.run([str(ROOT / '.venv' / 'bin' / 'python'), '-m', 'pytest', '-q',
                           '-p', 'no:cacheprovider', '-p', 'timeline_plugin',
                           *(args or ['test'])], cwd=ROOT, env=env, check=False)
    print(f'pytest exited with status {done.returncode}; timeline in {timeline}\n')
    return timeline


def show(timeline: Path) -> int:
    starts: dict[str, float] = {}
    tests: list[tuple[str, float, float]] = []
    background: dict[str, float] = {}
    session = None
    for line in timeline.read_text(encoding='utf-8').splitlines():
        row = json.loads(line)
        if row['kind'] == 'start':
            starts[row['test']] = row['t']
        elif row['kind'] == 'end':
            tests.append((row['test'], starts.pop(row['test'], row['t']), row['t']))
        elif row['kind'] == 'background':
            background[row['test']] = row['t']
        else:
            session = row['t']
    if not tests:
        print(f'{timeline}: no test ran', file=sys.stderr)
        return 1
    end = session if session is not None else tests[-1][2]
    phases = {'core': [t for t in tests if t[0].startswith('test/core/')],
              'nodes': [t for t in tests if t[0].startswith('test/nodes/')]}
    print(f'session: {end:6.1f} s, {len(tests)} tests')
    for name, rows in phases.items():
        if not rows:
            continue
        first, last = rows[0][1], rows[-1][2]
        busy = sum(e - s for _, s, e in rows)
        print(f'{name} phase: {first:6.1f} -> {last:6.1f} s ({last - first:5.1f} s), '
              f'{len(rows)} tests, {busy:5.1f} s inside tests')
        if name == 'core':
            for run_name, t in sorted(background.items(), key=lambda kv: kv[1]):
                print(f'  background run {run_name:12s} ended at {t:6.1f} s')
        for test, s, e in sorted(rows, key=lambda r: r[1] - r[2])[:LONGEST]:
            print(f'  {e - s:6.1f} s  {test}')
    return 0


def main() -> int:
    if sys.argv[1:2] == ['--read']:
        if len(sys.argv) != 3:
            print(__doc__, file=sys.stderr)
            return 2
        return show(Path(sys.argv[2]))
    return show(run(sys.argv[1:]))


if __name__ == '__main__':
    sys.exit(main())
