"""``size``: motor sizing checked against per-row ``solve`` and a hand-written trapezoid."""

import contextlib
import csv
import io
import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.analysis import sizing
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.csv_io import read_setpoints
from upspru_dynamics.analysis.motors import catalog_from_dict, load_catalog
from upspru_dynamics.core.parameters import parameters_from_dict

SETPOINT = 't z qx qy qz qw vz wx wy wz az dwx dwy dwz jz ddwx ddwy ddwz'.split()
SIZING = ['actuator', 'peak_torque', 'rms_torque', 'peak_speed', 'peak_power',
          'required_work', 'regenerative_work']
MOTOR_KEYS = ('name', 'rated_torque', 'peak_torque', 'max_speed', 'rotor_inertia')


def read_csv(path):
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def write_rows(path, header, rows):
    with open(path, 'w', newline='') as f:
        csv.writer(f).writerows([header] + [[repr(float(v)) for v in r] for r in rows])
    return path


def trajectory(path, start, end, duration, rate):
    assert main(['trajectory', '--start', *map(str, start), '--end', *map(str, end),
                 '--duration', str(duration), '--rate', str(rate), '-o', str(path)]) == 0
    return path


def row_states(path):
    """Make the PlatformState of each row, field by field from the columns (not via csv_io)."""
    header, rows = read_csv(path)
    out = []
    for r in rows:
        c = dict(zip(header, map(float, r)))
        get = c.get
        out.append((c['t'], PlatformState(
            position=(0, 0, c['z']), orientation=(c['qx'], c['qy'], c['qz'], c['qw']),
            linear_velocity=(0, 0, c['vz']), angular_velocity=(c['wx'], c['wy'], c['wz']),
            linear_acceleration=(0, 0, c['az']),
            angular_acceleration=(c['dwx'], c['dwy'], c['dwz']),
            linear_jerk=(0, 0, get('jz', 0.0)),
            angular_jerk=(get('ddwx', 0.0), get('ddwy', 0.0), get('ddwz', 0.0)))))
    return out


def trapezoid(t, f):
    """Trapezoid rule by hand: sum of (t[k+1] - t[k]) (f[k] + f[k+1]) / 2."""
    total = 0.0
    for k in range(len(t) - 1):
        total += (t[k + 1] - t[k]) * (f[k] + f[k + 1]) / 2.0
    return total


def reference_needs(model, paths):
    """Per actuator: the sizing.csv values from per-row solve() and ``trapezoid``."""
    peak_tau, peak_speed, peak_power = np.zeros(4), np.zeros(4), np.zeros(4)
    tau2, req, regen, duration = np.zeros(4), np.zeros(4), np.zeros(4), 0.0
    for path in paths:
        rows = row_states(path)
        t = [r[0] for r in rows]
        sols = [model.solve(s) for _, s in rows]
        duration += t[-1] - t[0]
        for i in range(4):
            tau = [s.tau[i] for s in sols]
            speed = [s.motor_speed[i] * 60.0 / (2.0 * math.pi) for s in sols]
            power = [s.tau[i] * s.motor_speed[i] for s in sols]
            peak_tau[i] = max(peak_tau[i], max(abs(x) for x in tau))
            peak_speed[i] = max(peak_speed[i], max(abs(x) for x in speed))
            peak_power[i] = max(peak_power[i], max(abs(x) for x in power))
            tau2[i] += trapezoid(t, [x * x for x in tau])
            req[i] += trapezoid(t, [abs(p) for p in power])
            regen[i] += trapezoid(t, [max(-p, 0.0) for p in power])
    return {'peak_torque': peak_tau, 'rms_torque': np.sqrt(tau2 / duration),
            'peak_speed': peak_speed, 'peak_power': peak_power, 'required_work': req,
            'regenerative_work': regen}


def sizing_csv(directory):
    header, rows = read_csv(directory / 'sizing.csv')
    assert header == SIZING
    assert [r[0] for r in rows] == ['0', '1', '2', '3']
    values = np.array([[float(x) for x in r[1:]] for r in rows])
    return {name: values[:, k] for k, name in enumerate(SIZING[1:])}


def motor_entry(name, rated, peak, speed, inertia):
    return dict(zip(MOTOR_KEYS, (name, rated, peak, speed, inertia)))


def write_catalog(path, motors):
    lines = ['motors:']
    for m in motors:
        lines.append(f'  - name: {m["name"]}')
        lines += [f'    {k}: {v}' for k, v in m.items() if k != 'name']
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.fixture(scope='module')
def motions(tmp_path_factory):
    d = tmp_path_factory.mktemp('motions')
    return (trajectory(d / 'a.csv', (0.40, -4, 6, 12), (0.50, 8, -6, 25), 1.2, 250),
            trajectory(d / 'b.csv', (0.50, 8, -6, 25), (0.42, 3, 4, 15), 0.6, 300))


@pytest.fixture(scope='module')
def sized(tmp_path_factory, motions):
    d = tmp_path_factory.mktemp('sized') / 'out'
    catalog = write_catalog(d.parent / 'motors.yaml', [
        motor_entry('small', 0.02, 0.05, 3000, '1e-7'),
        motor_entry('mid', 0.1, 0.3, 5000, '2.5e-6'),
        motor_entry('big', 0.3, 0.9, 5000, "'0.05 kg*cm^2'")])
    assert main(['size', *map(str, motions), '-o', str(d), '--motors', str(catalog)]) == 0
    return d, catalog


def test_sizing_matches_per_row_solve_and_trapezoid(model, motions, sized):
    got, want = sizing_csv(sized[0]), reference_needs(model, motions)
    for name in want:
        np.testing.assert_allclose(got[name], want[name], rtol=1e-10, atol=1e-15,
                                   err_msg=name)


def test_at_rest_rms_equals_static_torque(tmp_path, model):
    quat = (0.02, -0.05, 0.12, math.sqrt(1 - 0.02 ** 2 - 0.05 ** 2 - 0.12 ** 2))
    times = [0.0, 0.1, 0.35, 0.4, 1.0, 2.5]          # non-uniform
    rows = [[t, 0.45, *quat] + [0.0] * 12 for t in times]
    path = write_rows(tmp_path / 'rest.csv', SETPOINT, rows)
    assert main(['size', str(path), '-o', str(tmp_path / 'out')]) == 0
    got = sizing_csv(tmp_path / 'out')
    static = np.abs(model.solve(PlatformState(position=(0, 0, 0.45), orientation=quat)).tau)
    np.testing.assert_allclose(got['rms_torque'], static, rtol=1e-12)
    np.testing.assert_allclose(got['peak_torque'], static, rtol=1e-12)
    for name in ('peak_speed', 'peak_power', 'required_work', 'regenerative_work'):
        assert np.all(got[name] == 0.0), name


@pytest.fixture(scope='module')
def recommended(tmp_path_factory, motions):
    """Size motion a, a catalog where mid fits best and huge fits too: (DIR, catalog, stdout)."""
    d = tmp_path_factory.mktemp('recommended')
    catalog = write_catalog(d / 'motors.yaml', [
        motor_entry('huge', 3.0, 9.0, 6000, '1e-5'),
        motor_entry('mid', 0.1, 0.3, 5000, '2.5e-6'),
        motor_entry('slow', 0.5, 1.5, 10, '2.5e-6')])
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main(['size', str(motions[0]), '-o', str(d / 'o'), '--motors',
                     str(catalog)]) == 0
    return d / 'o', catalog, stdout.getvalue()


def test_time_reverse_same_peaks(tmp_path, motions, recommended):
    header, rows = read_csv(motions[0])
    values = np.array(rows, dtype=float)
    col = {name: k for k, name in enumerate(header)}
    back = values[::-1].copy()
    back[:, col['t']] = values[-1, col['t']] - back[:, col['t']]
    for name in ('vz', 'wx', 'wy', 'wz', 'jz', 'ddwx', 'ddwy', 'ddwz'):   # odd in time
        back[:, col[name]] *= -1.0
    reverse = write_rows(tmp_path / 'reverse.csv', header, back)
    fwd_dir, catalog, _ = recommended       # motion a forward, sized with this catalog
    assert main(['size', str(reverse), '-o', str(tmp_path / 'rev'), '--motors',
                 str(catalog)]) == 0
    fwd, rev = sizing_csv(fwd_dir), sizing_csv(tmp_path / 'rev')
    for name in ('peak_torque', 'rms_torque', 'peak_speed', 'peak_power', 'required_work'):
        np.testing.assert_allclose(rev[name], fwd[name], rtol=1e-9, err_msg=name)
    # P flips sign: what was regenerated is now delivered, and the other way round
    np.testing.assert_allclose(rev['regenerative_work'],
                               fwd['required_work'] - fwd['regenerative_work'], rtol=1e-9)


def model_with_rotor(helpers, inertia, robot='robot_dict'):
    data = getattr(helpers, robot)()
    data['actuator']['rotor_inertia'] = inertia
    return RobotModel(parameters_from_dict(data))


@pytest.mark.parametrize('robot', ['robot_dict', 'offset_robot_dict'])   # gear 2.5, lead 5 mm
def test_rotor_inertia_changes_torque_by_jm_g_qdd_exactly(motions, helpers, robot):
    model = RobotModel(parameters_from_dict(getattr(helpers, robot)()))
    motion = sizing.read_motion(model, motions[0])
    _, states, _ = read_setpoints(motions[0])
    qdd = model.solve_batch(states).qdd
    for inertia in (0.0, 3e-6, 4e-5):
        motor = catalog_from_dict({'motors': [motor_entry('m', 1, 2, 3000, inertia)]})[0]
        want = model_with_rotor(helpers, inertia, robot).solve_batch(states).tau
        got = sizing.motor_torque(motion, motor, model.parameters.rotor_inertia)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
        extra = (inertia - model.parameters.rotor_inertia) * model.transmission * qdd
        np.testing.assert_allclose(got - motion.tau, extra, rtol=1e-12, atol=1e-16)


def test_motor_margins_with_own_rotor_inertia(motions, sized, helpers):
    header, rows = read_csv(sized[0] / 'motors.csv')
    assert header == ['actuator', 'motor', 'fits', 'peak_torque_margin', 'rms_torque_margin',
                      'speed_margin']
    assert [(r[0], r[1]) for r in rows] == [(str(i), m) for i in range(4)
                                            for m in ('small', 'mid', 'big')]
    catalog = {m.name: m for m in load_catalog(sized[1])}
    assert catalog['big'].rotor_inertia == pytest.approx(5e-6, rel=1e-12)
    for name, motor in catalog.items():
        want = reference_needs(model_with_rotor(helpers, motor.rotor_inertia), motions)
        margins = {
            'peak_torque_margin': (motor.peak_torque - want['peak_torque']) / motor.peak_torque,
            'rms_torque_margin': (motor.rated_torque - want['rms_torque']) / motor.rated_torque,
            'speed_margin': (motor.max_speed - want['peak_speed']) / motor.max_speed}
        mine = [r for r in rows if r[1] == name]
        for key, k in (('peak_torque_margin', 3), ('rms_torque_margin', 4),
                       ('speed_margin', 5)):
            np.testing.assert_allclose([float(r[k]) for r in mine], margins[key],
                                       rtol=1e-9, atol=1e-12, err_msg=f'{name} {key}')
        fits = np.all([margins[k] >= 0 for k in margins], axis=0)
        assert [r[2] for r in mine] == ['true' if f else 'false' for f in fits]


def test_recommendation_on_stdout(recommended):
    out_dir, _, out = recommended
    for i in range(4):
        line = next(x for x in out.splitlines() if x.startswith(f'actuator {i}: '))
        assert line.startswith(f'actuator {i}: mid (') and 'also fit: huge' in line
    assert (out_dir / 'torque_speed.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_no_motor_fits_says_so(tmp_path, motions, capsys):
    catalog = write_catalog(tmp_path / 'motors.yaml', [
        motor_entry('tiny', 1e-4, 2e-4, 10, 0), motor_entry('slow', 1, 2, 100, 0)])
    assert main(['size', str(motions[0]), '-o', str(tmp_path / 'o'), '--motors',
                 str(catalog)]) == 0
    out = capsys.readouterr().out
    assert out.count('NO motor fits') == 4
    assert 'closest slow' in out


@pytest.mark.parametrize('edit, key, problem', [
    (lambda m: m.pop('peak_torque'), 'peak_torque', 'missing'),
    (lambda m: m.update(rated_torque=-0.1), 'rated_torque', 'positive'),
    (lambda m: m.update(max_speed="'3000 furlongs'"), 'max_speed', 'unknown unit'),
    (lambda m: m.update(rotor_inertia="'1e-6 kg*m^3'"), 'rotor_inertia', 'unknown unit'),
    (lambda m: m.update(rotor_inertia=-1e-6), 'rotor_inertia', 'non-negative'),
    (lambda m: m.update(color='red'), 'color', 'unknown key'),
    (lambda m: m.update(max_speed='fast'), 'max_speed', 'expected a number'),
    (lambda m: m.update(max_speed='.nan'), 'max_speed', 'finite'),
    (lambda m: m.update(peak_torque=0.01), 'peak_torque', 'below rated_torque'),
    (lambda m: m.update(max_speed='true'), 'max_speed', 'expected a number'),
])
def test_bad_catalog_names_motor_and_key(tmp_path, motions, capsys, edit, key, problem):
    good = motor_entry('ok', 0.1, 0.3, 5000, '2.5e-6')
    bad = motor_entry('broken', 0.1, 0.3, 5000, '2.5e-6')
    edit(bad)
    catalog = write_catalog(tmp_path / 'motors.yaml', [good, bad])
    out = tmp_path / 'out'
    assert main(['size', str(motions[0]), '-o', str(out), '--motors', str(catalog)]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and str(catalog) in err
    assert "motor 'broken'" in err and f'{key}:' in err and problem in err, err
    assert not out.exists()


@pytest.mark.parametrize('text, problem', [
    ('motors: []\n', 'non-empty list'),
    ('motor:\n  - name: x\n', "one top-level key 'motors'"),
    ('motors:\n  - name: a\n    rated_torque: 1\n    peak_torque: 1\n    max_speed: 1\n'
     '    rotor_inertia: 0\n  - name: a\n    rated_torque: 1\n    peak_torque: 1\n'
     '    max_speed: 1\n    rotor_inertia: 0\n', "motor 'a': name: duplicated"),
    ('motors:\n  - rated_torque: 1\n', 'motor entry 0: name: missing'),
    ('motors: [\n', 'not valid YAML'),
])
def test_bad_catalog_structure(tmp_path, text, problem):
    path = tmp_path / 'motors.yaml'
    path.write_text(text)
    with pytest.raises(ValueError, match=problem) as info:
        load_catalog(path)
    assert str(path) in str(info.value)


def test_unreadable_catalog(tmp_path, motions, capsys):
    missing = tmp_path / 'nope.yaml'
    assert main(['size', str(motions[0]), '-o', str(tmp_path / 'o'), '--motors',
                 str(missing)]) == 1
    err = capsys.readouterr().err
    assert str(missing) in err and 'cannot read motor catalog' in err
    assert not (tmp_path / 'o').exists()


def test_catalog_units_and_example_file():
    motors = load_catalog(sizing.Path(__file__).resolve().parents[2] / 'config'
                          / 'motors.example.yaml')
    assert motors and all('illustrative' in m.name for m in motors)
    m = catalog_from_dict({'motors': [motor_entry('u', '320 mN*m', '0.95 N·m', '100 rad/s',
                                                  '0.5 g*cm^2')]})[0]
    assert (m.rated_torque, m.peak_torque) == pytest.approx((0.32, 0.95), rel=1e-12)
    assert m.max_speed == pytest.approx(100 * 60 / (2 * math.pi), rel=1e-12)
    assert m.rotor_inertia == pytest.approx(0.5e-7, rel=1e-12)


def test_bad_csv_names_file_and_line_and_leaves_nothing(tmp_path, motions, capsys):
    header, rows = read_csv(motions[1])
    rows[3][header.index('wy')] = 'abc'
    bad = tmp_path / 'bad.csv'
    with open(bad, 'w', newline='') as f:
        csv.writer(f).writerows([header] + rows)
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    assert main(['size', str(motions[0]), str(bad), '-o', str(out)]) == 1
    err = capsys.readouterr().err
    assert f'{bad}: line 5, column ' in err and "'wy'" in err and 'non-numeric' in err
    assert sorted(p.name for p in out.iterdir()) == ['keep.txt']
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith('.')] == []


def test_one_row_file_refused(tmp_path, capsys):
    path = write_rows(tmp_path / 'one.csv', SETPOINT,
                      [[0.0, 0.45, 0, 0, 0.0871557, 0.9961947] + [0.0] * 12])
    assert main(['size', str(path), '-o', str(tmp_path / 'o')]) == 1
    err = capsys.readouterr().err
    assert f'{path}: line 2' in err and 'at least 2 rows' in err
    assert not (tmp_path / 'o').exists()


def test_failure_while_writing_leaves_nothing(tmp_path, motions, monkeypatch, capsys):
    def broken(path, *args, **kwargs):
        path.write_bytes(b'half a figure')
        raise RuntimeError('figure failed')

    monkeypatch.setattr(sizing, 'torque_speed_figure', broken)
    out = tmp_path / 'out'
    assert main(['size', str(motions[0]), '-o', str(out)]) == 1
    assert 'figure failed' in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('start, end, rate, warned, not_warned', [
    ((0.57, 0, 0, 15), (0.60, 0, 0, 15), 50, 'with a joint outside its limits',
     'inverse condition'),
    ((0.45, 6, -4, 10), (0.45, 6, -4, -10), 90, "below the watchdog's error threshold 0.004",
     'outside its limits'),                           # through zero yaw: near-singular
])
def test_rows_the_node_refuses_are_warned(tmp_path, capsys, start, end, rate, warned,
                                          not_warned):
    path = trajectory(tmp_path / 'motion.csv', start, end, 1, rate)
    assert main(['size', str(path), '-o', str(tmp_path / 'o')]) == 0
    err = capsys.readouterr().err
    assert 'warning' in err and warned in err and str(path) in err
    assert not_warned not in err
