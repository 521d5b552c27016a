"""Design sweeps on Dask: a LocalCluster this test starts on loopback (two worker processes)
must give exactly the rows of a run in this process, and so must the CLI's own local cluster
and a differential evolution whose generations are spread over the workers."""

from __future__ import annotations

import csv
from pathlib import Path
import subprocess
import sys

from conftest import ROOT
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.sweep import COLUMNS, load_sweep, pareto, run_point

SWEEP = """mode: optimize
grid:
  mass_kg: [1150, 1600]
  cycle: [udds, hwfet]
  material: [A228]
  bounds:
    table1: {}
    compact: {D_s: [8, 120], N_a: [20, 80]}
optimizer: {maxiter: 12, popsize: 6, seed: 3}
"""


def rows_of(path: Path) -> list[dict[str, str]]:
    """The CSV's rows without the wall time (the only column that may differ)."""
    with path.open(encoding='utf-8') as handle:
        return [{k: v for k, v in r.items() if k != 'wall_s'} for r in csv.DictReader(handle)]


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'rbla_ros.evaluation.cli', *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_a_sweep_on_a_local_cluster_equals_the_run_in_this_process(tmp_path: Path) -> None:
    distributed = pytest.importorskip('distributed')
    pq = pytest.importorskip('pyarrow.parquet')
    spec = tmp_path / 'sweep.yaml'
    # One mass: 4 points (1 mass x 2 cycles x 1 material x 2 bound sets) keep both workers
    # busy and each of the four runs under 10 s.
    spec.write_text(SWEEP.replace('mass_kg: [1150, 1600]', 'mass_kg: [1150]'), encoding='utf-8')
    sweep = load_sweep(spec)
    assert len(sweep.points) == 4
    from rbla_ros.evaluation.sweep import write_table

    here = [run_point(p) for p in sweep.points]  # in this process, one after another
    write_table(here, tmp_path / 'here')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster:
        done = cli('sweep', str(spec), '--scheduler', cluster.scheduler_address, '--out',
                   str(tmp_path / 'cluster'))
        assert done.returncode == 0, done.stdout + done.stderr
        assert 'on 2 Dask workers' in done.stdout
        assert done.stdout.count('/4] ') == 4  # progress, a line per point
        population = cli('sweep', str(spec), '--scheduler', cluster.scheduler_address,
                         '--parallel', 'population', '--out', str(tmp_path / 'population'))
        assert population.returncode == 0, population.stdout + population.stderr
        # The generation map sends each objective once; a new objective must be sent again
        # even where it takes the address of the last one, collected (CPython reuses it).
        import functools

        from rbla_ros.evaluation.cluster import mapper

        with distributed.Client(cluster) as client:
            mapped = mapper(client)
            for floor in (1.0, 2.0, 3.0):
                assert mapped(functools.partial(max, floor), [0.0, 2.5]) == [floor, max(
                    floor, 2.5)]
    local = cli('sweep', str(spec), '--workers', '2', '--out', str(tmp_path / 'local'))
    assert local.returncode == 0, local.stdout + local.stderr
    assert 'local processes' in local.stdout
    expected = rows_of(tmp_path / 'here' / 'sweep.csv')
    assert [r['index'] for r in expected] == [str(i) for i in range(4)]
    for run in ('cluster', 'population', 'local'):
        assert rows_of(tmp_path / run / 'sweep.csv') == expected, run
        assert (tmp_path / run / 'pareto.png').stat().st_size > 10_000
    table = pq.read_table(tmp_path / 'cluster' / 'sweep.parquet').to_pylist()
    assert [r['eta_obj_mpg'] for r in table] == [r['eta_obj_mpg'] for r in here]
    assert list(table[0]) == list(COLUMNS)


def test_the_pareto_front_by_hand() -> None:
    """Gain up, mass down: (10 kg, 1 %) and (20 kg, 3 %) are on the front; (20 kg, 2 %) is
    beaten by (20 kg, 3 %), (30 kg, 3 %) by it too; an infeasible point never counts."""
    def row(mass: float, gain: float, ok: bool = True) -> dict[str, object]:
        return {'added_mass_kg': mass, 'gain_pct': gain, 'feasible': ok}

    rows = [row(20, 2), row(10, 1), row(30, 3), row(20, 3), row(5, 9, False)]
    assert [(r['added_mass_kg'], r['gain_pct']) for r in pareto(rows)] == [(10, 1), (20, 3)]


@pytest.mark.parametrize(('text', 'key'), [
    (SWEEP.replace('mode: optimize', 'mode: guess'), 'mode'),
    (SWEEP.replace('[A228]', '[steel]'), 'grid.material'),
    (SWEEP.replace('[udds, hwfet]', '[udds, nowhere.csv]'), 'grid.cycle'),
    (SWEEP.replace('[1150, 1600]', '[1150, -3]'), 'grid.mass_kg'),
    (SWEEP.replace('D_s: [8, 120]', 'D_s: [120, 8]'), 'grid.bounds.compact'),
    (SWEEP.replace('D_s: [8, 120]', 'X: [1, 2]'), 'grid.bounds.compact'),
    (SWEEP + 'constraints: {wire: 3}\n', 'constraints.wire'),
    (SWEEP + 'colour: red\n', 'colour'),
])
def test_bad_sweep_files_name_the_key(tmp_path: Path, text: str, key: str) -> None:
    spec = tmp_path / 'bad.yaml'
    spec.write_text(text, encoding='utf-8')
    with pytest.raises(ConfigError) as err:
        load_sweep(spec)
    assert err.value.name == f'{spec}: {key}', str(err.value)


def test_the_command_refuses_a_bad_sweep_file_with_exit_2(tmp_path: Path) -> None:
    spec = tmp_path / 'bad.yaml'
    spec.write_text(SWEEP.replace('[A228]', '[steel]'), encoding='utf-8')
    done = cli('sweep', str(spec), '--out', str(tmp_path / 'out'))
    assert done.returncode == 2 and 'grid.material' in done.stderr, done.stderr
    assert not (tmp_path / 'out').exists()  # refused before any work


def test_an_evaluate_sweep_judges_table1_on_both_cycles(tmp_path: Path) -> None:
    """Table 1 evaluated at 1150 kg on both cycles: its spring breaks the builder's fatigue
    margin (n_f sigma = 1.25 x 1021 MPa = 1276 MPa, above the 1030 MPa endurance limit for a
    life of more than 10^6 launches), so both rows are infeasible; the gain is the energy
    delivered over E, larger in the city (test_design_v2 derives both from the trace)."""
    spec = tmp_path / 'evaluate.yaml'
    spec.write_text('mode: evaluate\ndesigns: [table1]\ngrid:\n  cycle: [udds, hwfet]\n',
                    encoding='utf-8')
    rows = [run_point(p) for p in load_sweep(spec).points]
    assert [(r['cycle'], r['bounds'], r['feasible']) for r in rows] == [
        ('udds', 'table1', False), ('hwfet', 'table1', False)]
    assert rows[0]['gain_pct'] > rows[1]['gain_pct'] > 4.0
    assert rows[0]['evaluations'] == 1
    bad = tmp_path / 'bad.yaml'
    bad.write_text('mode: evaluate\ngrid: {bounds: {a: {}}}\n', encoding='utf-8')
    with pytest.raises(ConfigError, match='only an optimize sweep has bounds'):
        load_sweep(bad)
