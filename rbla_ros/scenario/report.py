"""One report per run: a terminal table, JUnit XML, Markdown with plots, a comparison (pure).

A run is a list of :class:`Outcome`, one per scenario.  ``results.json`` keeps it, so that two
runs (two controller builds, or two parameter sets, on the same scenarios) can be compared
later with :func:`compare`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
import json
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from rbla_ros.errors import ConfigError
from rbla_ros.scenario.checks import CheckResult


@dataclass
class Outcome:
    """One scenario's run: its checks, how long it took, where its files are."""

    name: str
    description: str
    checks: list[CheckResult] = field(default_factory=list)
    wall_s: float = 0.0
    bag: str = ''
    plot: str = ''
    error: str = ''
    #: Where the wall time went, by phase, in order [s] (``rbla_hil run``'s breakdown).
    phases: dict[str, float] = field(default_factory=dict)
    #: When the nodes had been started, on the wall clock that their logs' stamps read [s].
    spawned_at: float = 0.0

    @property
    def passed(self) -> bool:
        """Every check passed and the run itself did not fail."""
        return not self.error and bool(self.checks) and all(c.passed for c in self.checks)

    @property
    def failed_checks(self) -> list[str]:
        """The labels of the checks that failed."""
        return [c.label for c in self.checks if not c.passed]


def summary_table(outcomes: Sequence[Outcome]) -> str:
    """The terminal table: one row per scenario, then the totals."""
    width = max([len(o.name) for o in outcomes] + [8])
    lines = [f'{"scenario":<{width}}  result  checks  wall [s]  failed checks',
             f'{"-" * width}  ------  ------  --------  -------------']
    for o in outcomes:
        ok = sum(c.passed for c in o.checks)
        failed = o.error or ', '.join(o.failed_checks) or '-'
        lines.append(f'{o.name:<{width}}  {"PASS" if o.passed else "FAIL":<6}  '
                     f'{ok:>2}/{len(o.checks):<3}  {o.wall_s:>8.1f}  {failed}')
    passed = sum(o.passed for o in outcomes)
    total = sum(o.wall_s for o in outcomes)
    lines.append(f'{passed} of {len(outcomes)} scenarios passed in {total:.1f} s')
    return '\n'.join(lines)


def junit_xml(outcomes: Sequence[Outcome], *, suite: str = 'rbla_hil') -> str:
    """JUnit XML: a test suite per scenario, a test case per check (its classname the scenario).

    A failed check is a failed case, so the counts are the checks': a scenario with two failed
    checks is two failures.  A scenario that did not run (an error) is one case, ``run``, with
    the error.  Each suite has the scenario's wall time and its checks' log; the root
    ``testsuites`` has the totals.
    """
    root = ElementTree.Element('testsuites', name=suite)
    totals = {'tests': 0, 'failures': 0, 'errors': 0}
    for o in outcomes:
        cases: list[tuple[str, str | None, str]] = (  # (name, failure or error, detail)
            [('run', 'error', o.error)] if o.error else
            [(c.label, None if c.passed else 'failure', c.detail) for c in o.checks])
        counts = {'tests': len(cases), 'failures': sum(k == 'failure' for _, k, _ in cases),
                  'errors': sum(k == 'error' for _, k, _ in cases)}
        node = ElementTree.SubElement(root, 'testsuite', {
            'name': o.name, 'time': f'{o.wall_s:.3f}', **{k: str(v) for k, v in counts.items()}})
        for name, kind, detail in cases:
            case = ElementTree.SubElement(node, 'testcase', classname=o.name, name=name,
                                          time='0.000')
            if kind is not None:
                ElementTree.SubElement(case, kind, message=detail[:200]).text = detail
        out = '\n'.join(f'{"PASS" if c.passed else "FAIL"} {c.label}: {c.detail}'
                        for c in o.checks)
        ElementTree.SubElement(node, 'system-out').text = out + (f'\nbag: {o.bag}' if o.bag
                                                                 else '')
        for k, v in counts.items():
            totals[k] += v
    root.attrib.update({k: str(v) for k, v in totals.items()},
                       time=f'{sum(o.wall_s for o in outcomes):.3f}')
    ElementTree.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ElementTree.tostring(
        root, encoding='unicode') + '\n'


def markdown(outcomes: Sequence[Outcome], *, title: str, folder: Path) -> str:
    """The Markdown report: the table, then each scenario with its checks and its plot."""
    lines = [f'# {title}', '', '| scenario | result | checks | wall [s] |', '|---|---|---|---|']
    for o in outcomes:
        ok = sum(c.passed for c in o.checks)
        lines.append(f'| [{o.name}](#{o.name.replace("_", "-")}) | '
                     f'{"PASS" if o.passed else "**FAIL**"} | {ok}/{len(o.checks)} | '
                     f'{o.wall_s:.1f} |')
    for o in outcomes:
        lines += ['', f'## {o.name}', '', o.description, '']
        if o.error:
            lines += [f'**Run failed:** {o.error}', '']
        for c in o.checks:
            lines.append(f'- {"PASS" if c.passed else "**FAIL**"} `{c.label}`: {c.detail}')
        if o.plot:
            rel = Path(o.plot).resolve().relative_to(folder.resolve()) if Path(
                o.plot).resolve().is_relative_to(folder.resolve()) else Path(o.plot)
            lines += ['', f'![{o.name}]({rel.as_posix()})']
        if o.bag:
            lines += ['', f'Bag: `{o.bag}`']
    return '\n'.join(lines) + '\n'


def save(outcomes: Sequence[Outcome], path: Path, *, label: str) -> None:
    """Write ``results.json`` for a later :func:`compare`."""
    doc = {'label': label, 'scenarios': [
        {**{k: v for k, v in asdict(o).items() if k != 'checks'}, 'passed': o.passed,
         'checks': [asdict(c) for c in o.checks]} for o in outcomes]}
    path.write_text(json.dumps(doc, indent=1), encoding='utf-8')


def load(path: Path) -> tuple[str, dict[str, dict[str, Any]]]:
    """A saved run: its label and, per scenario, its outcome and its checks' outcomes.

    Raises:
        ConfigError: naming the file if it is not a results.json.

    """
    target = path / 'results.json' if path.is_dir() else path
    try:
        doc = json.loads(target.read_text(encoding='utf-8'))
        return str(doc['label']), {s['name']: s for s in doc['scenarios']}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(str(target), f'not a rbla_hil results.json: {err}') from err


@dataclass(frozen=True)
class Comparison:
    """What differs between two saved runs: changed outcomes, and scenarios only one ran."""

    changes: list[str]
    only: dict[str, list[str]]

    def lines(self) -> list[str]:
        """The changes, then one line per run for the scenarios only it has."""
        return self.changes + [f'only in {label}: {", ".join(names)}'
                               for label, names in self.only.items() if names]


def compare(a: Path, b: Path) -> Comparison:
    """Every outcome that differs between two saved runs, on the scenarios both ran.

    Raises:
        ConfigError: naming a file that is not a results.json.

    """
    label_a, runs_a = load(a)
    label_b, runs_b = load(b)
    changes = []
    for name in sorted(set(runs_a) & set(runs_b)):
        ra, rb = runs_a[name], runs_b[name]
        if ra['passed'] != rb['passed']:
            changes.append(f'{name}: {_word(ra["passed"])} in {label_a}, '
                           f'{_word(rb["passed"])} in {label_b}')
        checks_a = {c['label']: c for c in ra['checks']}
        checks_b = {c['label']: c for c in rb['checks']}
        for check in sorted(set(checks_a) | set(checks_b)):
            ca, cb = checks_a.get(check), checks_b.get(check)
            if ca is None or cb is None or ca['passed'] != cb['passed']:
                changes.append(f'  {name} {check}: '
                               f'{_word(ca["passed"]) if ca else "absent"} -> '
                               f'{_word(cb["passed"]) if cb else "absent"} '
                               f'({cb["detail"] if cb else ""})')
    return Comparison(changes, {label_a: sorted(set(runs_a) - set(runs_b)),
                                label_b: sorted(set(runs_b) - set(runs_a))})


def _word(passed: bool) -> str:
    return 'PASS' if passed else 'FAIL'
