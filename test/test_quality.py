"""ruff over the whole package and mypy (strict on the pure core), as part of the test run."""

from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

from conftest import ROOT
import pytest

BIN = Path(sys.executable).parent
CORE = ['errors', 'drivetrain', 'springs', 'design', 'longitudinal', 'rig', 'policy', 'params',
        'analysis', 'cycle', 'vehicle', 'bag', 'replay', 'bagtool', 'can_codec', 'epa',
        'optimize', 'designtool', 'reproduction']
#: Beyond numpy, scipy and yaml: the bag format is written and read by the mcap library, and
#: the CAN frames are packed by cantools.
EXTRA_IMPORTS = {'bag': {'mcap'}, 'can_codec': {'cantools'}}


def _run(argv: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff() -> None:
    done = _run([str(BIN / 'ruff'), 'check', 'rbla_ros', 'test', 'bench', 'setup.py'])
    assert done.returncode == 0, done.stdout + done.stderr


def test_mypy_strict_core() -> None:
    done = _run([str(BIN / 'mypy'), '--strict'] + [f'rbla_ros/{m}.py' for m in CORE])
    assert done.returncode == 0, done.stdout + done.stderr


def test_mypy_package() -> None:
    done = _run([str(BIN / 'mypy'), 'rbla_ros'])
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize('module', CORE)
def test_core_never_imports_rclpy(module: str) -> None:
    """The core imports only the standard library, numpy, scipy, yaml and itself."""
    tree = ast.parse((ROOT / 'rbla_ros' / f'{module}.py').read_text(encoding='utf-8'))
    allowed = ({'numpy', 'scipy', 'yaml', 'rbla_ros'} | set(sys.stdlib_module_names)
               | EXTRA_IMPORTS.get(module, set()))
    for node in ast.walk(tree):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
        for name in names:
            assert name.split('.')[0] in allowed, f'{module} imports {name}'
