"""The colcon layout that `ros2 run rbla_ros <executable>` uses on a full ROS 2 install."""

from __future__ import annotations

from pathlib import Path
import shutil
import subprocess
import sys

from conftest import ROOT, spin_until
import pytest

COLCON = Path(sys.executable).with_name('colcon')


@pytest.fixture(scope='module')
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """colcon build of a copy of the tracked sources, in a fresh workspace."""
    if not COLCON.exists():
        pytest.skip(f'colcon is not installed beside {sys.executable}')
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'rbla_ros'
    files = subprocess.run(['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    for name in files:
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, src / name)
    done = subprocess.run([str(COLCON), 'build', '--base-paths', 'src'], cwd=ws,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return ws / 'install'


def test_layout(install: Path) -> None:
    pkg = install / 'rbla_ros'
    for exe in ('plant_emulator', 'mode_controller', 'rig_demo', 'can_bridge', 'can_hop',
                'rbla_design'):
        assert (pkg / 'lib' / 'rbla_ros' / exe).is_file(), exe
    assert (pkg / 'share' / 'rbla_ros' / 'package.xml').is_file()
    assert (pkg / 'share' / 'rbla_ros' / 'config' / 'rig.yaml').is_file()
    assert (pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'rbla_ros').is_file()


def test_installed_executable_takes_params_file(install: Path, ros: tuple[object, object],
                                                tmp_path: Path) -> None:
    """Run install/rbla_ros/lib/rbla_ros/mode_controller as `ros2 run` would, from setup.bash.

    The params file sets spring_angle_max_rad = 4.2, so the controller reports a full
    threshold of 4.2 - pi/16 - 0.05 - 0.2 = 3.75365 rad on /diagnostics (the shift's travel,
    the charge margin and the slip margin of rig.yaml).
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    params = tmp_path / 'params.yaml'
    params.write_text('mode_controller:\n  ros__parameters:\n    spring_angle_max_rad: 4.2\n'
                      '    diagnostics_period_s: 0.2\n', encoding='utf-8')
    share = install / 'rbla_ros' / 'share' / 'rbla_ros' / 'config' / 'rig.yaml'
    exe = install / 'rbla_ros' / 'lib' / 'rbla_ros' / 'mode_controller'
    # PYTHONPATH is cleared so that only the colcon install, not this checkout, is importable.
    script = (f'unset PYTHONPATH; source {install}/setup.bash && exec {exe} --ros-args '
              f'--params-file {share} --params-file {params}')
    context, executor = ros
    node = Node('colcon_probe', context=context)  # type: ignore[arg-type]
    executor.add_node(node)  # type: ignore[attr-defined]
    seen: list[dict[str, str]] = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: seen.extend(
        {kv.key: kv.value for kv in s.values} for s in m.status if 'mode_controller' in s.name),
        10)
    proc = subprocess.Popen(['bash', '-c', script], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        started = spin_until(executor, lambda: bool(seen), 30.0)
        if not started:
            proc.terminate()
            pytest.fail(proc.communicate(timeout=20)[0])
        assert float(seen[-1]['full_threshold_rad']) == pytest.approx(3.75365, abs=1e-5)
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    where = subprocess.run(
        ['bash', '-c', f'unset PYTHONPATH; source {install}/setup.bash && cd / && '
         f'{sys.executable} -c "import rbla_ros; print(rbla_ros.__file__)"'],
        capture_output=True, text=True).stdout
    assert where.startswith(str(install / 'rbla_ros' / 'lib')), where
