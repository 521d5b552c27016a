"""The numba cache: another process reads the compiled cycle loop instead of compiling it,
and a loop compiled with a callee is compiled afresh when the callee's file changes."""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path
import subprocess
import sys
import textwrap

from conftest import ROOT
import pytest

from rbla_ros import jit

pytestmark = pytest.mark.skipif(not jit.enabled(), reason='numba is not installed')

#: One UDDS evaluation of the paper's Table 1 design; prints E_L and the loop's cache record.
EVALUATE = textwrap.dedent("""
    import json
    from rbla_ros import jit
    from rbla_ros.control.policy import decide_step
    from rbla_ros.evaluation.epa import cycle_steps, evaluate, TABLE1
    from rbla_ros.model.cycle import load_cycle
    result = evaluate(TABLE1, load_cycle())
    stats = jit.compiled(cycle_steps, decide_step=decide_step).stats
    print(json.dumps({'e_l': result.e_l_j, 'hits': sum(stats.cache_hits.values()),
                      'misses': sum(stats.cache_misses.values())}))
""")


def test_another_process_reads_the_cycle_loop_from_the_cache() -> None:
    """This process evaluates the UDDS (reading cycle_steps from the cache beside the source
    tree, or compiling it and writing it there); a fresh interpreter then finds it there (a
    hit, no miss) and computes the same E_L to the last digit.  With the compiled kernel
    passed to the loop as an argument, every process missed: numba types that argument by the
    object's identity."""
    from rbla_ros.evaluation.epa import evaluate, TABLE1
    from rbla_ros.model.cycle import load_cycle

    here = evaluate(TABLE1, load_cycle()).e_l_j
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for name in ('RBLA_NO_JIT', 'NUMBA_CACHE_DIR'):
        env.pop(name, None)
    done = subprocess.run([sys.executable, '-c', EVALUATE], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    there = json.loads(done.stdout.strip().splitlines()[-1])
    assert (there['hits'], there['misses']) == (1, 0)
    assert there['e_l'] == here > 0


def test_a_changed_callee_is_compiled_afresh_not_read_stale(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """loop(x) returns step(x); step is x + 1, then its file says x + 2.  numba's cache stamps
    the loop's own file only, which did not change: without the callee's digest in the cached
    name the new dispatcher would read the old code from the cache and answer 4 for x = 3,
    not 5.  (Both modules are loaded afresh after the edit, as a new process loads them; the
    cache is numba's own, beside them.)"""
    if os.environ.get('NUMBA_CACHE_DIR'):
        pytest.skip('NUMBA_CACHE_DIR moves the cache away from the modules')
    (tmp_path / 'rbla_callee.py').write_text('def step(x):\n    return x + 1\n',
                                             encoding='utf-8')
    (tmp_path / 'rbla_loop.py').write_text(
        'from rbla_callee import step\n\n\ndef loop(x):\n    return step(x)\n',
        encoding='utf-8')
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        import rbla_callee
        import rbla_loop

        first = jit.compiled(rbla_loop.loop, step=rbla_callee.step)
        assert first(3) == 4
        assert sum(first.stats.cache_misses.values()) == 1  # compiled, and written
        (tmp_path / 'rbla_callee.py').write_text('def step(x):\n    return x + 2\n',
                                                 encoding='utf-8')
        importlib.invalidate_caches()
        importlib.reload(rbla_callee)
        importlib.reload(rbla_loop)
        again = jit.compiled(rbla_loop.loop, step=rbla_callee.step)
        assert again is not first
        assert again(3) == 5
    finally:
        for name in ('rbla_callee', 'rbla_loop'):
            sys.modules.pop(name, None)


def test_a_callee_must_be_the_one_the_loop_calls() -> None:
    """Interpreted, the loop calls what its module binds: a callee named for another function,
    or for a name the loop never calls, is refused by name."""
    from rbla_ros.control.policy import decide_step, initial_state
    from rbla_ros.evaluation.epa import cycle_steps

    with pytest.raises(ValueError, match='decide_step, which in its module is not'):
        jit.compiled(cycle_steps, decide_step=initial_state)
    with pytest.raises(ValueError, match='does not call initial_state'):
        jit.compiled(cycle_steps, initial_state=initial_state)
    assert jit.compiled(cycle_steps, decide_step=decide_step) is not cycle_steps
