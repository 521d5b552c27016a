"""ruff over the whole package, mypy (strict; the ROS shells may call untyped rclpy), and the
layering rule."""

from __future__ import annotations

import ast
from pathlib import Path
import re
import subprocess
import sys

from conftest import Background, ROOT
import pytest

BIN = Path(sys.executable).parent
PACKAGE = ROOT / 'rbla_ros'
#: The folders that may use ROS: the node shells and the apps that start and watch them.
ROS_LAYERS = {'nodes', 'apps'}
#: What the pure layers import beyond the standard library, numpy, scipy and yaml, per folder:
#: the bag format is the mcap library's (its chunks zstd), frames are packed by cantools (their
#: E2E CRC from a table that crccheck, cantools' CRC library, fills) and sent by python-can,
#: plots (of the design tools and the scenario runs) are matplotlib's, and a ROS install's share
#: directory is found by ament_index_python.
LAYER_IMPORTS = {'': {'numba'}, 'bag': {'mcap', 'zstandard'},
                 'can': {'cantools', 'crccheck', 'can'},
                 'evaluation': {'matplotlib', 'pyarrow', 'distributed'},
                 'params': {'ament_index_python'},
                 'scenario': {'matplotlib'}}


def layer(path: Path) -> str:
    """The folder under rbla_ros/ that ``path`` lies in ('' for a top-level module)."""
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else ''


CORE = sorted(p for p in PACKAGE.rglob('*.py') if layer(p) not in ROS_LAYERS)


def _run(argv: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff() -> None:
    done = _run([str(BIN / 'ruff'), 'check', 'rbla_ros', 'test', 'bench', 'setup.py'])
    assert done.returncode == 0, done.stdout + done.stderr


#: mypy's first run in a fresh clone takes 13-18 s of CPU and does not depend on the clock, so
#: it starts with the session, beside the core tests (conftest's ``Background``).
Background.add('mypy', 'mypy_run', ['-m', 'mypy', 'rbla_ros'], 0)


@pytest.fixture(scope='module')
def mypy_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str]:
    """mypy's exit status and output."""
    code, output, _ = Background.result('mypy', tmp_path_factory.mktemp('mypy'))
    return code, output


def test_mypy(mypy_run: tuple[int, str]) -> None:
    """One mypy run over the package, with setup.cfg's options: strict everywhere, except that
    the ROS shells (nodes/, apps/) may call rclpy's untyped functions."""
    code, output = mypy_run
    assert code == 0, output


def test_mypy_is_strict_by_configuration() -> None:
    """The options the run above uses are strict: an untyped function is an error."""
    done = _run([str(BIN / 'mypy'), '-c', 'def f(x): return x'])
    assert done.returncode == 1 and 'no-untyped-def' in done.stdout, done.stdout


def test_the_layers_are_the_folders() -> None:
    """Every module sits in a layer folder; only errors.py, graph.py and jit.py are shared."""
    top = {p.name for p in PACKAGE.glob('*.py')}
    assert top == {'__init__.py', 'errors.py', 'graph.py', 'jit.py'}, top


@pytest.mark.parametrize('path', CORE, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_core_never_imports_ros(path: Path) -> None:
    """Outside nodes/ and apps/: the standard library, numpy, scipy, yaml, rbla_ros and the
    folder's own libraries (LAYER_IMPORTS), never rclpy or a message package."""
    allowed = ({'numpy', 'scipy', 'yaml', 'rbla_ros'} | set(sys.stdlib_module_names)
               | LAYER_IMPORTS.get(layer(path), set()))
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [node.module or ''] if isinstance(node, ast.ImportFrom) and node.level == 0
                 else [])
        for name in names:
            assert name.split('.')[0] in allowed, f'{path.relative_to(ROOT)} imports {name}'


#: The node modules that are entry points (setup.py's console_scripts under rbla_ros.nodes).
NODE_ENTRIES = {'rbla_ros.nodes.' + n for n in ('plant_emulator', 'mode_controller',
                                                'mcap_logger', 'bag_replay', 'can_bridge')}


def test_no_layer_imports_a_node() -> None:
    """Nothing imports a node's entry module: shared code lives elsewhere (nodes/common.py,
    or a node's own helper modules such as plant_outputs), and the apps start nodes by module.
    """
    setup = (ROOT / 'setup.py').read_text(encoding='utf-8')
    assert NODE_ENTRIES == {m for m in re.findall(r'= (rbla_ros\.nodes\.\w+):main', setup)}
    for path in PACKAGE.rglob('*.py'):
        if layer(path) == 'apps':
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.ImportFrom) and (node.module or '').startswith(
                    'rbla_ros.nodes.'):
                assert node.module not in NODE_ENTRIES, (
                    f'{path.relative_to(ROOT)} imports {node.module}')


def _imports(path: Path) -> set[str]:
    """The rbla_ros modules ``path`` imports, at any depth of its code (a deferred import in a
    function is an edge too)."""
    modules = {'.'.join(p.relative_to(ROOT).with_suffix('').parts) for p in PACKAGE.rglob('*.py')}
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for alias in node.names:  # `from rbla_ros.control import realtime`: a module
                sub = f'{node.module}.{alias.name}'
                found.add(sub if sub in modules else node.module)
    return {m for m in found if m in modules and not m.endswith('__init__')}


def test_no_import_cycle_between_modules() -> None:
    """No module imports, at any depth and by any path, one that imports it back (a cycle
    makes the import order decide what exists; issue 19 found evaluation.epa and
    evaluation.constraints importing each other).  A depth-first walk of the import graph."""
    graph = {'.'.join(p.relative_to(ROOT).with_suffix('').parts): _imports(p)
             for p in PACKAGE.rglob('*.py') if p.name != '__init__.py'}
    state: dict[str, int] = {}  # 1: on the walk's path, 2: done
    path: list[str] = []

    def walk(module: str) -> None:
        state[module] = 1
        path.append(module)
        for target in sorted(graph.get(module, ())):
            if state.get(target) == 1:
                cycle = path[path.index(target):] + [target]
                raise AssertionError('import cycle: ' + ' -> '.join(cycle))
            if target not in state:
                walk(target)
        path.pop()
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            walk(module)


def test_few_type_ignores() -> None:
    """At most 10 ``type: ignore`` comments in the package (issue 19 counted 20): each is a
    place where the types say less than the code, and an untyped library's calls are excluded
    in setup.cfg (``untyped_calls_exclude``) instead of at every call."""
    found = [f'{p.relative_to(ROOT)}:{n}' for p in PACKAGE.rglob('*.py')
             for n, line in enumerate(p.read_text(encoding='utf-8').splitlines(), 1)
             if '# type: ignore' in line]
    assert len(found) <= 10, found
