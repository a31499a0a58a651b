"""The command line: help, error reporting, trajectory, singularity map, progress bar."""

import io
import math
from pathlib import Path
import struct
import subprocess
import sys

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.progress import Progress
from upspru_dynamics.analysis.singularity_map import inverse_condition_grid, watchdog_thresholds
from upspru_dynamics.core.csv_table import SETPOINT_COLUMNS as SETPOINT

REPO = Path(__file__).resolve().parents[2]
QUATERNION = slice(SETPOINT.index('qx'), SETPOINT.index('qw') + 1)   # CSV columns qx..qw


def run(*args):
    return subprocess.run([sys.executable, '-m', 'upspru_dynamics', *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)


def test_help():
    res = run('--help')
    assert res.returncode == 0
    for name in ('analyze', 'example', 'trajectory', 'singularity-map'):
        assert name in res.stdout


@pytest.mark.parametrize('name', ['analyze', 'example', 'trajectory', 'singularity-map'])
def test_subcommand_help(name, capsys):
    with pytest.raises(SystemExit) as info:
        main([name, '--help'])
    assert info.value.code == 0
    assert '--output' in capsys.readouterr().out


def test_error_is_one_line_without_traceback(tmp_path):
    missing = tmp_path / 'nope.csv'
    res = run('analyze', str(missing), '-o', str(tmp_path / 'out.csv'))
    assert res.returncode == 1
    assert res.stderr.count('\n') == 1 and 'Traceback' not in res.stderr
    assert res.stderr.startswith('upspru_dynamics: error: ') and str(missing) in res.stderr
    assert not (tmp_path / 'out.csv').exists()


def test_bad_config_named(tmp_path, capsys):
    bad = tmp_path / 'robot.yaml'
    bad.write_text('gravity: 9.81\n')
    src = tmp_path / 'in.csv'
    src.write_text('t,z\n0,0.4\n')
    assert main(['analyze', str(src), '-o', str(tmp_path / 'o.csv'), '--config', str(bad)]) == 1
    err = capsys.readouterr().err
    assert str(bad) in err and 'missing' in err


def test_usage_errors_exit_2(tmp_path):
    res = run('trajectory', '--start', '0.4', '0', '0', '10', '--end', '0.5', '0', '0', '20',
              '--duration', '-1', '-o', str(tmp_path / 'x.csv'))
    assert res.returncode == 2 and 'positive' in res.stderr
    assert run('no-such-command').returncode == 2


def test_trajectory_rate_and_ends(tmp_path):
    out = tmp_path / 'sp.csv'
    assert main(['trajectory', '--start', '0.42', '0', '0', '10', '--end', '0.48', '0', '0',
                 '30', '--duration', '0.5', '--rate', '100', '-o', str(out)]) == 0
    v = np.loadtxt(out, delimiter=',', skiprows=1)
    assert v.shape == (51, 18)
    np.testing.assert_allclose(np.diff(v[:, SETPOINT.index('t')]), 0.01, rtol=1e-9)
    # pure yaw from 10 to 30 degrees: q = (0, 0, sin(yaw / 2), cos(yaw / 2))
    for row, yaw in ((v[0], 10.0), (v[-1], 30.0)):
        half = math.radians(yaw) / 2
        np.testing.assert_allclose(row[QUATERNION], [0, 0, math.sin(half), math.cos(half)],
                                   atol=1e-12)
    # the yaw rate wz integrates (trapezoid) to the 20 degree change
    t, wz = v[:, SETPOINT.index('t')], v[:, SETPOINT.index('wz')]
    assert np.trapezoid(wz, t) == pytest.approx(math.radians(20.0), rel=1e-4)


def png_size(path):
    data = Path(path).read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    return struct.unpack('>II', data[16:24])


def test_singularity_map(tmp_path, capsys):
    out = tmp_path / 'map.png'
    assert main(['singularity-map', '-o', str(out), '--z', '0.45', '--yaw', '10',
                 '--resolution', '41']) == 0
    assert png_size(out) == (800, 650)
    assert 'warn 0.01, error 0.004' in capsys.readouterr().out


def test_singularity_grid_matches_core():
    model = RobotModel.default()
    roll = np.array([-10.0, 0.0, 5.0])
    pitch = np.array([-3.0, 7.0])
    grid = inverse_condition_grid(model, 0.45, 10.0, roll, pitch)
    assert grid.shape == (2, 3)
    from upspru_dynamics.core.trajectory import euler_to_quaternion
    q = euler_to_quaternion(math.radians(5.0), math.radians(7.0), math.radians(10.0))
    assert grid[1, 2] == pytest.approx(model.singularity((0, 0, 0.45), q)[1], rel=1e-12)
    # doc/model.md §4: about 0.033 at 10 degrees of yaw, level platform
    flat = inverse_condition_grid(model, 0.45, 10.0, np.array([0.0]), np.array([0.0]))
    assert 0.025 < flat[0, 0] < 0.04


def test_thresholds_from_file_or_defaults(tmp_path):
    node = tmp_path / 'node.yaml'
    node.write_text('dynamics_node:\n  ros__parameters:\n    watchdog:\n'
                    '      warn_threshold: 0.02\n      error_threshold: 0.005\n')
    assert watchdog_thresholds(node)[:2] == (0.02, 0.005)
    assert watchdog_thresholds()[2].endswith('dynamics_node.yaml')    # the packaged one
    with pytest.raises(ValueError, match='missing.yaml: cannot read'):
        watchdog_thresholds(tmp_path / 'missing.yaml')        # asked for: never a default
    node.write_text('dynamics_node:\n  ros__parameters:\n    watchdog.warn_treshold: 0.02\n')
    with pytest.raises(ValueError, match="did you mean 'watchdog.warn_threshold'"):
        watchdog_thresholds(node)
    node.write_text('/**:\n  ros__parameters:\n    watchdog: {warn_threshold: 0.003}\n')
    with pytest.raises(ValueError, match="'watchdog.error_threshold' = 0.004 must be below"):
        watchdog_thresholds(node)                             # the table's rule, as the node


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_only_on_a_terminal():
    quiet = io.StringIO()
    with Progress('x', 10, stream=quiet, delay=0.0) as bar:
        bar.update(5)
    assert quiet.getvalue() == ''
    tty = FakeTerminal()
    with Progress('x', 10, stream=tty, delay=0.0) as bar:
        bar.update(5)
    assert '50.0%' in tty.getvalue() and tty.getvalue().endswith('\n')
    short = FakeTerminal()
    with Progress('x', 10, stream=short, delay=60.0) as bar:   # short run: nothing drawn
        bar.update(10)
    assert short.getvalue() == ''


def test_the_console_script_is_on_the_venvs_path():
    """Check ``upspru_dynamics`` sits beside the venv's python (make setup links it)."""
    script = Path(sys.executable).parent / 'upspru_dynamics'
    assert script.exists(), f'{script} missing: make setup links it into the venv'
    result = subprocess.run([str(script), '--help'], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0 and 'SUBCOMMAND' in result.stdout, result.stderr
