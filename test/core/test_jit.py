"""The numba cache: a second process reads the compiled cycle loop instead of compiling it,
and a loop compiled with a callee is compiled afresh when the callee's file changes.

Both run fresh interpreters.  The first uses the cache beside the source tree, as every
process of the suite does (a cold compile there is one the rest of the suite then skips); the
second a cache folder of its own (``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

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


def fresh(code: str, cache: Path | None, *path: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([*(str(p) for p in path), str(ROOT)]))
    env.pop('RBLA_NO_JIT', None)
    env.pop('NUMBA_CACHE_DIR', None)
    if cache is not None:
        env['NUMBA_CACHE_DIR'] = str(cache)
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_second_process_reads_the_cycle_loop_from_the_cache() -> None:
    """The first process reads cycle_steps from the cache or compiles it and writes it there
    (one or the other, once); the second finds it there (a hit, no miss) and computes the same
    E_L to the last digit.  With the kernel passed as an argument, every process missed."""
    first = fresh(EVALUATE, None)
    second = fresh(EVALUATE, None)
    assert first['hits'] + first['misses'] == 1
    assert (second['hits'], second['misses']) == (1, 0)
    assert second['e_l'] == first['e_l'] > 0


def test_a_changed_callee_is_compiled_afresh_not_read_stale(tmp_path: Path) -> None:
    """loop(x) returns step(x); step is x + 1, then its file says x + 2.  numba's cache stamps
    the loop's own file only, which did not change: without the callee's digest in the cached
    name the second process would read the first one's code and answer 4 for x = 3, not 5.
    (The first test shows that a second process does read the cache.)"""
    package = tmp_path / 'src'
    package.mkdir()
    (package / 'callee.py').write_text('def step(x):\n    return x + 1\n', encoding='utf-8')
    (package / 'loop.py').write_text(
        'from callee import step\n\n\ndef loop(x):\n    return step(x)\n', encoding='utf-8')
    code = textwrap.dedent("""
        import json
        from rbla_ros import jit
        import callee, loop
        print(json.dumps({'y': jit.compiled(loop.loop, step=callee.step)(3)}))
    """)
    cache = tmp_path / 'cache'
    assert fresh(code, cache, package) == {'y': 4}
    (package / 'callee.py').write_text('def step(x):\n    return x + 2\n', encoding='utf-8')
    assert fresh(code, cache, package) == {'y': 5}


def test_a_callee_must_be_the_one_the_loop_calls() -> None:
    """Interpreted, the loop calls what its module binds: a callee named for another function,
    or for a name the loop never calls, is refused by name."""
    from rbla_ros.control.policy import decide_step, initial_state
    from rbla_ros.evaluation.epa import cycle_steps

    with pytest.raises(ValueError, match='decide_step, which in its module is not'):
        jit.compiled(cycle_steps, decide_step=initial_state)
    with pytest.raises(ValueError, match='does not call initial_state'):
        jit.bound(cycle_steps, {'initial_state': initial_state}, 'x')
    assert jit.compiled(cycle_steps, decide_step=decide_step) is not cycle_steps
