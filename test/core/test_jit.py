"""The numba cache: a second process reads the compiled cycle loop instead of compiling it,
and a loop compiled with a callee is compiled afresh when the callee's file changes.

Both run fresh interpreters on a cache folder of their own (``NUMBA_CACHE_DIR``), so neither
depends on, nor touches, the cache beside the installed package.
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


def fresh(code: str, cache: Path, *path: Path) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache),
               PYTHONPATH=os.pathsep.join([*(str(p) for p in path), str(ROOT)]))
    env.pop('RBLA_NO_JIT', None)
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_second_process_reads_the_cycle_loop_from_the_cache(tmp_path: Path) -> None:
    """The first process compiles cycle_steps (a miss, written to the cache); the second finds
    it there (a hit, no miss) and computes the same E_L to the last digit."""
    first = fresh(EVALUATE, tmp_path)
    second = fresh(EVALUATE, tmp_path)
    assert (first['hits'], first['misses']) == (0, 1)
    assert (second['hits'], second['misses']) == (1, 0)
    assert second['e_l'] == first['e_l'] > 0


def test_a_changed_callee_is_compiled_afresh_not_read_stale(tmp_path: Path) -> None:
    """loop(x) returns step(x); step is x + 1, then its file says x + 2.  numba's cache stamps
    the loop's own file only, which did not change: without the callee's digest in the cached
    name the second process would read the first one's code and answer 4 for x = 3, not 5."""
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
    assert fresh(code, cache, package) == {'y': 4}  # read from the cache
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
