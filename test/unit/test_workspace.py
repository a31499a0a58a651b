"""``workspace``: each row against ``model.singularity``, ``solve`` at rest and the limits."""

import csv
import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState
from upspru_dynamics.analysis import workspace
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.logic.watchdog import WatchdogConfig

COLUMNS = ['z', 'roll', 'pitch', 'yaw', 'reachable', 'inverse_condition',
           'tau0', 'tau1', 'tau2', 'tau3']


@pytest.fixture(scope='module')
def grid_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('ws') / 'out'
    args = ['workspace', '-o', str(out), '--z-steps', '4', '--angle-steps', '7',
            '--max-angle', '24']
    return out, args


@pytest.fixture(scope='module')
def result(grid_run):
    out, args = grid_run
    import contextlib
    import io
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(args) == 0
    with open(out / 'workspace.csv', newline='') as f:
        rows = list(csv.reader(f))
    return out, rows[0], rows[1:], text.getvalue()


def test_grid_layout(model, result):
    _, header, rows, _ = result
    assert header == COLUMNS
    assert len(rows) == 4 * 7 ** 3
    lo, hi = model.joint_limits[0]
    z = sorted({float(r[0]) for r in rows})
    np.testing.assert_allclose(z, np.linspace(lo, hi, 4), rtol=0, atol=1e-15)
    for k in (1, 2, 3):
        np.testing.assert_allclose(sorted({float(r[k]) for r in rows}),
                                   np.linspace(-24, 24, 7), rtol=0, atol=1e-12)
    first = [tuple(map(float, r[:4])) for r in rows[:8]]
    assert first[0][:3] == first[6][:3] != first[7][:3] and first[0][3] == -24.0   # yaw fastest


def test_rows_equal_singularity_and_solve_at_rest(model, ref, helpers, result):
    _, _, rows, _ = result
    threshold = WatchdogConfig().error_threshold
    lim = model.joint_limits
    reachable_count = 0
    for r in rows:
        z, roll, pitch, yaw = map(float, r[:4])
        quat = helpers.euler_quat(math.radians(roll), math.radians(pitch), math.radians(yaw))
        _, icond = model.singularity((0, 0, z), quat)
        assert float(r[5]) == pytest.approx(icond, rel=1e-9, abs=1e-14)
        q = ref.ik(z, quat)
        expect = bool(icond >= threshold and np.all((q >= lim[:, 0]) & (q <= lim[:, 1])))
        assert r[4] == ('true' if expect else 'false'), r
        if expect:
            reachable_count += 1
            tau = model.solve(PlatformState(position=(0, 0, z), orientation=quat)).tau
            np.testing.assert_allclose([float(x) for x in r[6:]], tau, rtol=1e-9, atol=1e-15)
        else:
            assert r[6:] == ['', '', '', '']
    assert 0 < reachable_count < len(rows)      # the grid shows both


def test_worst_static_torque_on_stdout(result):
    _, _, rows, text = result
    reach = [r for r in rows if r[4] == 'true']
    for i in range(4):
        worst = max(abs(float(r[6 + i])) for r in reach)
        line = next(x for x in text.splitlines() if x.startswith(f'actuator {i}: '))
        assert float(line.split()[2]) == pytest.approx(worst, rel=1e-3)
    assert f'{len(reach):,}' in text


def test_figures_written(result):
    out = result[0]
    for name in ('workspace_reachable.png', 'workspace_torque.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert sorted(p.name for p in out.iterdir()) == ['workspace.csv',
                                                     'workspace_reachable.png',
                                                     'workspace_torque.png']


def test_batch_grid_equals_csv(model, result):
    _, _, rows, _ = result
    grid = workspace.workspace_grid(model, 4, 7, 24)
    assert grid.reachable.ravel().tolist() == [r[4] == 'true' for r in rows]
    np.testing.assert_array_equal(grid.inverse_condition.ravel(), [float(r[5]) for r in rows])


@pytest.mark.parametrize('args, problem', [
    (['--z-steps', '1'], 'integer >= 2'),
    (['--angle-steps', 'x'], 'integer >= 2'),
    (['--max-angle', '0'], 'positive'),
    (['--max-angle', '200'], '(0, 180]'),
])
def test_usage_errors(tmp_path, capsys, args, problem):
    with pytest.raises(SystemExit) as info:
        main(['workspace', '-o', str(tmp_path / 'o'), *args])
    assert info.value.code == 2 and problem in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()


@pytest.mark.parametrize('args, problem', [
    (['--z-steps', '1000', '--angle-steps', '200'], 'exceeds'),
])
def test_bad_grid_is_an_error(tmp_path, capsys, args, problem):
    assert main(['workspace', '-o', str(tmp_path / 'o'), *args]) == 1
    assert problem in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()


def test_failure_leaves_nothing(tmp_path, monkeypatch, capsys):
    def broken(path, grid):
        path.write_bytes(b'half')
        raise RuntimeError('figure failed')

    monkeypatch.setattr(workspace, 'torque_figure', broken)
    out = tmp_path / 'out'
    assert main(['workspace', '-o', str(out), '--z-steps', '2', '--angle-steps', '3']) == 1
    assert 'figure failed' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    out.mkdir()                                   # an existing directory: left as it was
    (out / 'keep.txt').write_text('mine')
    assert main(['workspace', '-o', str(out), '--z-steps', '2', '--angle-steps', '3']) == 1
    assert [p.name for p in out.iterdir()] == ['keep.txt']


def test_output_is_a_file(tmp_path, capsys):
    target = tmp_path / 'file'
    target.write_text('x')
    assert main(['workspace', '-o', str(target), '--z-steps', '2', '--angle-steps', '3']) == 1
    assert 'not a directory' in capsys.readouterr().err
    assert target.read_text() == 'x'


@pytest.mark.parametrize('name', ['size', 'workspace'])
def test_help(name, capsys):
    with pytest.raises(SystemExit) as info:
        main([name, '--help'])
    assert info.value.code == 0
    assert '--output' in capsys.readouterr().out


def test_inverse_kinematics_equal_reference_and_singularity(model, ref, helpers, rng):
    z = rng.uniform(0.35, 0.55, 50)
    quats = np.array([helpers.euler_quat(*rng.uniform(-0.4, 0.4, 3)) for _ in z])
    position = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    q, det, icond = model.inverse_kinematics(position, quats)
    assert q.shape == (50, 4)
    np.testing.assert_allclose(q, [ref.ik(zk, qk) for zk, qk in zip(z, quats)], rtol=1e-13)
    same = model.singularity(position, quats)
    np.testing.assert_array_equal(det, same[0])
    np.testing.assert_array_equal(icond, same[1])
    one, det, icond = model.inverse_kinematics((0, 0, 0.45), (0, 0, 0, 2.0))   # normalised
    np.testing.assert_allclose(one, ref.ik(0.45, (0, 0, 0, 1)), rtol=1e-13)
    assert abs(det) < 1e-12 and isinstance(icond, float)      # home pose: singular, fine
    with pytest.raises(ValueError, match='inverse_kinematics'):
        model.inverse_kinematics((0, 0, np.nan), (0, 0, 0, 1))
