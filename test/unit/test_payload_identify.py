"""
The offline payload routine: ``excite --payload``, a noisy closed-loop log, ``identify --payload``.

The log is the closed loop (``simulate``) of the packaged robot's feedforward
on a plant that carries a known payload, with the noise of a real drive's
joint states (2e-7 m on q, 2e-4 N m on tau): the estimate must find the
payload the plant carried, and its files must load.
"""

import csv

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis import identify
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.csv_io import read_setpoints
from upspru_dynamics.core.payload import Payload
from upspru_dynamics.core.simulation import simulate
import yaml

POSITION_NOISE, EFFORT_NOISE = 2e-7, 2e-4
LOAD = Payload.of(1.5, [0.03, -0.02, 0.05],
                  [[0.01, 0.0005, 0.0], [0.0005, 0.012, 0.0], [0.0, 0.0, 0.015]])


def run(argv, capsys):
    """Run the command line: (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope='module')
def logged(tmp_path_factory):
    """Return (directory, motion CSV, log CSV) of the loaded plant's noisy 10 s log."""
    root = tmp_path_factory.mktemp('payload')
    motion = root / 'motion.csv'
    assert main(['excite', '--payload', '-o', str(motion), '--evaluations', '300']) == 0
    t, states, _ = read_setpoints(motion)
    assert t[-1] == pytest.approx(10.0)              # the payload's default duration
    robot = RobotModel.default()
    result = simulate(robot, t, states, plant_model=robot.with_payload(LOAD))
    rng = np.random.default_rng(3)
    q = result.q + rng.normal(0.0, POSITION_NOISE, result.q.shape)
    tau = result.tau + rng.normal(0.0, EFFORT_NOISE, result.tau.shape)
    log = root / 'log.csv'
    with open(log, 'w', newline='') as out:
        writer = csv.writer(out)
        writer.writerow(identify.LOG_COLUMNS)
        rows = np.column_stack([t, q, tau]).tolist()
        writer.writerows([[repr(v) for v in row] for row in rows])
    return root, motion, log


def test_the_payload_is_found_within_a_percent_and_a_millimetre(logged, capsys):
    """Check mass, COM (and the inertia the motion excites) against the plant's payload."""
    root, _, log = logged
    code, out, err = run(['identify', '--payload', log, '-o', root / 'id'], capsys)
    assert code == 0, err
    text = (root / 'id' / 'payload.yaml').read_text()
    found = yaml.safe_load(text)['payload']
    assert found['mass'] == pytest.approx(LOAD.mass, rel=0.01)
    assert np.abs(np.array(found['com']) - LOAD.com).max() <= 1e-3
    np.testing.assert_allclose(found['inertia'], LOAD.inertia, atol=2e-3)
    assert out.startswith('mass 1.4') or out.startswith('mass 1.5')
    assert 'COM in {P}' in out
    with open(root / 'id' / 'payload.csv', newline='') as handle:
        rows = list(csv.DictReader(handle))
    assert [r['parameter'] for r in rows][:2] == ['payload.mass', 'payload.mx']
    assert list(rows[0]) == list(identify.PAYLOAD_CSV_COLUMNS)
    assert (root / 'id' / 'residuals.png').stat().st_size > 10000


def test_the_written_section_makes_a_robot_yaml(logged, capsys, helpers, tmp_path):
    """Check payload.yaml's section in a robot YAML gives the loaded robot."""
    root, _, log = logged
    out = tmp_path / 'id'
    assert run(['identify', '--payload', log, '-o', out], capsys)[0] == 0
    data = helpers.robot_dict()
    data.update(yaml.safe_load((out / 'payload.yaml').read_text()))
    path = tmp_path / 'robot_loaded.yaml'
    path.write_text(yaml.safe_dump(data))
    model = RobotModel.from_yaml(path)
    assert model.payload.mass == pytest.approx(LOAD.mass, rel=0.01)
    # a declared prior: the same log with the found payload declared finds it again
    code, again, err = run(['identify', '--payload', log, '-o', tmp_path / 'again',
                            '--config', path], capsys)
    assert code == 0, err
    found = yaml.safe_load((tmp_path / 'again' / 'payload.yaml').read_text())['payload']
    assert found['mass'] == pytest.approx(model.payload.mass, rel=1e-3)


def test_a_log_at_rest_leaves_the_inertia_at_the_prior(capsys, tmp_path):
    """Check a motionless log finds the mass and says the inertia stayed at the prior."""
    from upspru_dynamics.core.trajectory import reference_example
    t = np.arange(1500) / 500.0
    states = reference_example()(np.zeros(t.shape[0]))
    sol = RobotModel.default().with_payload(LOAD).solve_batch(states, parts=False)
    log = tmp_path / 'rest.csv'
    with open(log, 'w', newline='') as out:
        writer = csv.writer(out)
        writer.writerow(identify.LOG_COLUMNS)
        rows = np.column_stack([t, sol.q, sol.tau]).tolist()
        writer.writerows([[repr(v) for v in row] for row in rows])
    code, out, err = run(['identify', '--payload', log, '-o', tmp_path / 'id'], capsys)
    assert code == 0, err
    assert 'kept at the declared payload' in out and 'payload.ixx' in out
    with open(tmp_path / 'id' / 'payload.csv', newline='') as handle:
        rows = {r['parameter']: r for r in csv.DictReader(handle)}
    assert rows['payload.izz']['identifiable'] == 'false'
