"""A pytest plugin for bench/suite_timeline.py: each test's start and end, and each background
run's end, as JSON lines in the file that RBLA_TIMELINE names."""

from __future__ import annotations

import json
import os
from pathlib import Path
import sys
import time
from typing import Any

import pytest

_T0 = time.monotonic()
_WALL0 = time.time()
_OUT = open(os.environ['RBLA_TIMELINE'], 'w', encoding='utf-8')  # noqa: SIM115 (the session's)


def _write(**row: Any) -> None:
    _OUT.write(json.dumps(row) + '\n')
    _OUT.flush()


def pytest_runtest_logstart(nodeid: str, location: object) -> None:
    _write(kind='start', test=nodeid, t=time.monotonic() - _T0)


def pytest_runtest_logfinish(nodeid: str, location: object) -> None:
    _write(kind='end', test=nodeid, t=time.monotonic() - _T0)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Each background run's end: the last write to its folder (its output and its run)."""
    background = getattr(sys.modules.get('conftest'), 'Background', None)
    for name, (_, folder) in getattr(background, 'started', {}).items():
        last = max(p.stat().st_mtime for p in [Path(folder), *Path(folder).rglob('*')])
        _write(kind='background', test=name, t=last - _WALL0)
    _write(kind='session', test='', t=time.monotonic() - _T0, status=int(exitstatus))
    _OUT.close()
