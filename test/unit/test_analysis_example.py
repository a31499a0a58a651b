"""``example``: the reference example's files, work table and figures, checked independently."""

import contextlib
import csv
import io
import math
from pathlib import Path
import struct

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.core.trajectory import reference_example

PAPER = ('4.471097', '0.018114', '0.030194', '0.020261', '4.539666')
# doc/model.md §8: start and end poses (z [m], roll, pitch, yaw [deg]) of the reference example
START = (0.38, -5.0, 5.0, 10.0)
END = (0.53, 10.0, -10.0, 20.0)


@pytest.fixture(scope='module')
def example(tmp_path_factory):
    """Run ``example -o DIR`` on the command line (in this process): DIR, stdout, work.csv."""
    out = tmp_path_factory.mktemp('example')
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main(['example', '-o', str(out)]) == 0
    with open(out / 'work.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    return out, stdout.getvalue(), rows


@pytest.fixture(scope='module')
def model():
    return RobotModel.default()


def png_size(path):
    data = Path(path).read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    assert data[12:16] == b'IHDR'
    return struct.unpack('>II', data[16:24])


@pytest.mark.parametrize('name', [f'fig{k}.png' for k in range(4, 9)])
def test_figures_are_pngs_of_the_documented_size(example, name):
    assert png_size(example[0] / name) == (1000, 800)   # 10 x 8 in at 100 dpi


def test_work_table_rows(example):
    _, stdout, rows = example
    assert [r['motor'] for r in rows] == ['0', '1', '2', '3', 'sum']
    for r in rows:
        assert r['converged'] == 'true'
        assert float(r['required_work_J']) > 0
        assert 0 < float(r['error_J']) <= (1e-6 if r['motor'] != 'sum' else 4e-6)
        assert int(r['n']) >= 1 and int(r['intervals']) == 2 ** int(r['n'])
    total = sum(float(r['required_work_J']) for r in rows[:4])
    assert float(rows[4]['required_work_J']) == pytest.approx(total, rel=1e-12)
    # printed beside the paper's Table 5, same order of magnitude
    for number in PAPER:
        assert number in stdout
    for r, paper in zip(rows, PAPER):
        assert 0.1 < float(r['required_work_J']) / float(paper) < 10


def test_work_equals_fine_trapezoid_within_reported_error(example, model):
    _, _, rows = example
    motion = reference_example()
    t = np.linspace(0.0, motion.duration, 2 ** 14 + 1)
    sol = model.solve_batch(motion(t), parts=False)
    power = sol.tau * sol.motor_speed          # P = tau theta_dot, not the core's own power
    fine_abs = np.trapezoid(np.abs(power), t, axis=0)
    fine_net = np.trapezoid(power, t, axis=0)
    fine_pos = np.trapezoid(np.maximum(power, 0.0), t, axis=0)
    for i in range(4):
        err = float(rows[i]['error_J'])
        assert abs(float(rows[i]['required_work_J']) - fine_abs[i]) <= err
        assert abs(float(rows[i]['net_work_J']) - fine_net[i]) <= err
        assert abs(float(rows[i]['positive_work_J']) - fine_pos[i]) <= err
    assert abs(float(rows[4]['required_work_J']) - fine_abs.sum()) <= float(rows[4]['error_J'])


def rotation(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll), angles in degrees."""
    a, b, c = (math.radians(x) for x in (roll, pitch, yaw))
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return rz @ ry @ rx


def potential_energy(params, pose):
    """V [J] of all bodies at a pose (z, roll, pitch, yaw [deg]), from doc/model.md §1-§2."""
    z, roll, pitch, yaw = pose
    rot = rotation(roll, pitch, yaw)
    p = np.array([0.0, 0.0, z])
    heights = [(params.platform_mass, (p + rot @ params.platform_com)[2]),
               # central platform strut: moves with q0 = z, COM e_u below A0
               (params.platform_strut_mass, z - params.platform_strut_com_offset)]
    for i in range(1, 4):
        b = params.base_points[i]
        a = p + rot @ params.platform_points[i]
        s = (a - b) / np.linalg.norm(a - b)
        heights.append((params.base_strut_mass, (b + params.base_strut_com_offset * s)[2]))
        heights.append((params.platform_strut_mass,
                        (a - params.platform_strut_com_offset * s)[2]))
    return params.gravity * sum(m * h for m, h in heights)


def test_net_work_equals_potential_energy_change(example, model):
    _, _, rows = example
    delta_v = potential_energy(model.parameters, END) - potential_energy(model.parameters, START)
    net = float(rows[4]['net_work_J'])
    assert delta_v > 1.0
    assert abs(net - delta_v) <= float(rows[4]['error_J']) + 1e-9 * abs(delta_v)


def test_example_csv(example):
    out = example[0]
    with open(out / 'example.csv', newline='') as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    assert header[:8] == ['t', 'q0', 'qd0', 'qdd0', 'qddd0', 'tau0', 'force0', 'power0']
    assert header[-6:-4] == ['det_jacobian', 'inverse_condition'] and len(header) == 163
    assert header[-4:] == [f'tau_friction{i}' for i in range(4)]
    t = np.array([float(r[0]) for r in rows])
    assert t[0] == 0.0 and t[-1] == 4.0 and len(rows) >= 4097
    # every sample the work integral used is in the file: a uniform grid refining 2^n
    n = max(int(r['n']) for r in example[2])
    assert (len(rows) - 1) % 2 ** n == 0
    np.testing.assert_allclose(np.diff(t), 4.0 / (len(rows) - 1), rtol=1e-9)


def test_example_failing_late_leaves_the_directory_as_it_was(tmp_path, monkeypatch, model):
    """An error while drawing (after the CSVs are written) leaves no file of the example."""
    from upspru_dynamics.analysis import example as example_module

    def broken(*args, **kwargs):
        raise RuntimeError('figure backend failed')

    monkeypatch.setattr(example_module, 'example_figures', broken)
    (tmp_path / 'keep.txt').write_text('mine')
    with pytest.raises(RuntimeError, match='figure backend'):
        example_module.run_example(tmp_path, model, error=1e-3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['keep.txt']
