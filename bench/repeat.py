"""Run tests many times in a row and print the counts: the evidence a flaky test needs.

    python bench/repeat.py test N [PYTEST_ARGS ...]    a selection N times, in this checkout
    python bench/repeat.py suite N                      bash .ci/run N times, each from a fresh
                                                        clone (its own venv), as CI runs it
    ... --hog                                           with a busy loop at nice 0 on every CPU

Each run gets its own ROS_DOMAIN_ID.  It prints one line per run (passed or failed, seconds,
pytest's summary line, then each skip with its reason) and the totals, and exits non-zero if
any run failed.  A failed run's output is kept in the folder printed at the end.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]


def hogs() -> list[subprocess.Popen[bytes]]:
    """A busy loop at nice 0 pinned to each CPU."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             preexec_fn=lambda c=cpu: os.sched_setaffinity(0, {c}))
            for cpu in sorted(os.sched_getaffinity(0))]


def summary_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ' passed' in ln or ' failed' in ln]
    return lines[-1].strip() if lines else '(no pytest summary)'


def main() -> int:
    args = [a for a in sys.argv[1:] if a != '--hog']
    hog = '--hog' in sys.argv
    if len(args) < 2 or args[0] not in ('test', 'suite'):
        print(__doc__, file=sys.stderr)
        return 2
    mode, count, extra = args[0], int(args[1]), args[2:]
    out = Path(tempfile.mkdtemp(prefix='rbla_repeat_'))
    burners = hogs() if hog else []
    failed = 0
    try:
        print(f'{mode} x {count}{" with a busy loop on every CPU" if hog else ""}', flush=True)
        for i in range(1, count + 1):
            # -rs: pytest names each skip and its reason (a void comparison says why).
            env = dict(os.environ, ROS_DOMAIN_ID=str(1 + (os.getpid() + 7 * i) % 100),
                       PYTEST_ADDOPTS=(os.environ.get('PYTEST_ADDOPTS', '') + ' -rs').strip())
            if mode == 'test':
                argv = [str(ROOT / '.venv' / 'bin' / 'python'), '-m', 'pytest', '-q',
                        '-p', 'no:cacheprovider', *(extra or ['test'])]
                cwd = ROOT
            else:
                # A fresh clone beside ../shared, as CI has it.
                cwd = ROOT.parent / f'ci-repeat-{os.getpid()}-{i}'
                subprocess.run(['git', 'clone', '-q', str(ROOT), str(cwd)], check=True)
                argv = ['bash', '.ci/run']
                env['CI'] = 'true'
            start = time.monotonic()
            done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
            seconds = time.monotonic() - start
            text = done.stdout + done.stderr
            ok = done.returncode == 0
            failed += not ok
            print(f'  run {i}: {"passed" if ok else "FAILED"} in {seconds:.0f} s: '
                  f'{summary_line(text)}', flush=True)
            for line in text.splitlines():
                if line.startswith('SKIPPED'):
                    print(f'    {line[:400]}', flush=True)
            if not ok:
                (out / f'run{i}.log').write_text(text, encoding='utf-8')
            if mode == 'suite':
                shutil.rmtree(cwd, ignore_errors=True)
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()
    print(f'{count - failed} passed, {failed} failed' + (f' (logs in {out})' if failed else ''))
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
