"""
The ``simulate`` subcommand: output columns, summary, figure, bad input, divergence.

The command line runs in this process (``cli.main``, what ``python -m
upspru_dynamics`` calls; test_cli.py and the README's blocks start that
process): its exit code, stdout and stderr as the shell would see them.
"""

import contextlib
import csv
import io
import types

import numpy as np
import pytest
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.csv_io import write_setpoints
from upspru_dynamics.core.simulation import RESULT_COLUMNS
from upspru_dynamics.core.trajectory import reference_example

#: doc/interface.md's columns, spelt out here (not taken from the code under test).
COLUMNS = ['t', 'z', 'qx', 'qy', 'qz', 'qw', 'vz', 'wx', 'wy', 'wz'] + [
    f'{name}{i}' for i in range(4) for name in ('q_ref', 'q', 'error', 'tau', 'tau_ff')]


def run(*args):
    """Run ``simulate ARGS``: returncode, stdout and stderr (a usage error exits 2)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(['simulate', *map(str, args)])
        except SystemExit as exc:                  # argparse: usage errors
            code = exc.code
    return types.SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


@pytest.fixture(scope='module')
def setpoints(tmp_path_factory):
    """Write the first second of the reference example at 1 kHz."""
    path = tmp_path_factory.mktemp('sim') / 'setpoints.csv'
    t = np.linspace(0.0, 1.0, 1001)
    write_setpoints(path, t, reference_example()(t))
    return path


def _rows(path):
    with open(path, newline='') as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


def test_simulate_writes_the_interface_columns(setpoints, tmp_path):
    out, fig = tmp_path / 'result.csv', tmp_path / 'error.png'
    res = run(setpoints, '-o', out, '--plot', fig)
    assert res.returncode == 0, res.stderr
    header, data = _rows(out)
    assert header == COLUMNS == list(RESULT_COLUMNS)
    assert data.shape == (1001, len(COLUMNS))
    col = {name: k for k, name in enumerate(header)}
    for i in range(4):
        err = data[:, col[f'error{i}']]
        assert np.array_equal(err, data[:, col[f'q{i}']] - data[:, col[f'q_ref{i}']])
        rms = np.sqrt(np.mean(err ** 2))
        assert rms <= 1e-6
        assert f'{rms:.3e}' in res.stdout
    assert np.array_equal(data[:, col['t']], np.linspace(0.0, 1.0, 1001))
    assert 'RMS without / with feedforward' in res.stdout
    png = fig.read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20000


def test_no_feedforward_and_plant_file(setpoints, tmp_path, helpers):
    import yaml
    heavy = helpers.robot_dict()
    heavy['platform']['mass'] *= 1.2
    plant = tmp_path / 'heavy.yaml'
    plant.write_text(yaml.safe_dump(heavy))
    errors = {}
    for flag in ([], ['--no-feedforward']):
        out = tmp_path / f'r{len(flag)}.csv'
        res = run(setpoints, '-o', out, '--plant', plant, *flag)
        assert res.returncode == 0, res.stderr
        header, data = _rows(out)
        errors[bool(flag)] = data[:, [header.index(f'error{i}') for i in range(4)]]
        if flag:
            assert np.all(data[:, [header.index(f'tau_ff{i}') for i in range(4)]] == 0.0)
    rms = {k: np.sqrt(np.mean(v ** 2, axis=0)) for k, v in errors.items()}
    assert np.all(rms[True] >= 3 * rms[False])


def test_bad_csv_names_the_line_and_writes_nothing(setpoints, tmp_path):
    lines = setpoints.read_text().splitlines()
    for line, edit, expected in ((5, lambda r: r.replace(r.split(',')[1], 'abc', 1),
                                  "line 5, column 'z': non-numeric value 'abc'"),
                                 (7, None, 'line 7'),):
        bad = list(lines)
        if edit is None:
            fields = bad[line - 1].split(',')
            fields[3] = '0.5'               # qy: a non-unit quaternion
            bad[line - 1] = ','.join(fields)
        else:
            bad[line - 1] = edit(bad[line - 1])
        src = tmp_path / 'bad.csv'
        src.write_text('\n'.join(bad) + '\n')
        out = tmp_path / 'out.csv'
        res = run(src, '-o', out, '--plot', tmp_path / 'f.png')
        assert res.returncode == 1
        assert expected in res.stderr and 'Traceback' not in res.stderr
        assert not out.exists() and not (tmp_path / 'f.png').exists()
        assert list(tmp_path.glob('.out.csv.*')) == []


def test_divergence_is_reported_not_written(setpoints, tmp_path):
    out = tmp_path / 'out.csv'
    res = run(setpoints, '-o', out, '--kp', 1, '--kd', 0.02, '--torque-limit', 100)
    assert res.returncode == 1
    assert res.stderr.startswith('upspru_dynamics: error: diverged at t = ')
    assert 'nan' not in res.stderr.lower() and not out.exists()


@pytest.mark.parametrize('args', [['--kp', '-1'], ['--kd', 'nan'], ['--torque-limit', '0']])
def test_usage_errors(setpoints, tmp_path, args):
    res = run(setpoints, '-o', tmp_path / 'o.csv', *args)
    assert res.returncode == 2 and not (tmp_path / 'o.csv').exists()
