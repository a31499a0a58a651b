"""
A payload on the platform (doc/model.md §12), against independent computations.

References: the robot YAML whose platform is written out here with the
combined mass, COM and inertia (the parallel-axis theorem by hand), the
torque difference of the two robots against the payload regressor, the
closed loop of that written-out robot, and noise-free synthetic residuals.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import RobotModel
from upspru_dynamics.core import identification, payload
from upspru_dynamics.core.parameters import parameters_from_dict
from upspru_dynamics.core.simulation import simulate
from upspru_dynamics.core.trajectory import reference_example

#: 1.5 kg, off-centre, with products of inertia (a seat tilted in {P}).
LOAD = {'mass': 1.5, 'com': [0.03, -0.02, 0.06],
        'inertia': [[0.012, 0.001, -0.0015], [0.001, 0.018, 0.0008], [-0.0015, 0.0008, 0.02]]}


def combined_dict(helpers, load):
    """Return the packaged robot's dict with the platform carrying ``load``, by hand."""
    data = helpers.robot_dict()
    plat = data['platform']
    robot = RobotModel.default().parameters
    m_p, c_p, i_p = robot.platform_mass, np.array(robot.platform_com), \
        robot.platform_inertia_tensor
    m_l, c_l, i_l = load['mass'], np.array(load['com']), np.array(load['inertia'])
    mass = m_p + m_l
    com = (m_p * c_p + m_l * c_l) / mass

    def shift(m, d):
        return m * (d @ d * np.eye(3) - np.outer(d, d))

    inertia = i_p + shift(m_p, c_p - com) + i_l + shift(m_l, c_l - com)
    plat.pop('solid', None)
    plat.update(mass=float(mass), com=com.tolist(), inertia=inertia.tolist())
    return data


@pytest.fixture(scope='module')
def states():
    """Return the reference example at 200 Hz (a batch)."""
    return reference_example().sample(200.0)[1]


def test_a_payload_is_the_combined_platform(helpers, states):
    """Check every torque against the robot whose platform is the combination, by hand."""
    robot = RobotModel.default()
    loaded = robot.with_payload(**LOAD)
    written = RobotModel(parameters_from_dict(combined_dict(helpers, LOAD)))
    a, b = loaded.solve_batch(states), written.solve_batch(states)
    for name in ('tau', 'force', 'power'):
        x, y = getattr(a, name), getattr(b, name)
        assert np.abs(x - y).max() <= 1e-12 * np.abs(y).max(), name
    for body in ('platform', 'platform_strut'):
        for cause in ('acceleration', 'velocity', 'gravity'):
            np.testing.assert_allclose(a.tau_parts[body][cause], b.tau_parts[body][cause],
                                       rtol=0, atol=1e-12 * np.abs(b.tau).max())
    one = loaded.solve(states[40])
    np.testing.assert_allclose(one.tau, b.tau[40], rtol=1e-12)
    # forward dynamics: the combined robot's accelerations
    fa = loaded.forward_dynamics(states[:50], b.tau[:50] * 1.1)
    fb = written.forward_dynamics(states[:50], b.tau[:50] * 1.1)
    assert np.abs(fa.data - fb.data).max() <= 1e-10 * np.abs(fb.data).max()
    assert loaded.payload == payload.Payload.of(**LOAD) and not robot.payload


def test_the_payload_regressor_gives_the_payload_torque(states):
    """Check Y_platform @ pi_L == tau(with payload) - tau(without), batch and one state."""
    robot = RobotModel.default()
    load = payload.Payload.of(**LOAD)
    y, names = robot.payload_regressor(states)
    assert names == payload.NAMES and y.shape == (states.batch_size, 4, 10)
    difference = robot.with_payload(load).solve_batch(states).tau - robot.solve_batch(states).tau
    assert np.abs(y @ load.standard() - difference).max() <= 1e-12 * np.abs(difference).max()
    one, _ = robot.payload_regressor(states[10])
    np.testing.assert_allclose(one @ load.standard(), difference[10], rtol=1e-10)


def test_no_payload_is_bit_for_bit(states):
    """Check a zero payload and an absent one give the robot's results bit for bit."""
    robot = RobotModel.default()
    for same in (robot.with_payload(0.0), robot.with_payload(payload.NONE)):
        assert same.parameters is same.robot_parameters
        assert np.array_equal(same.solve_batch(states).flat, robot.solve_batch(states).flat)
    loaded = robot.with_payload(**LOAD)
    back = loaded.with_payload(0.0)
    assert np.array_equal(back.solve_batch(states).flat, robot.solve_batch(states).flat)


def test_the_closed_loop_of_a_loaded_plant(helpers, states):
    """Check simulate on the loaded plant equals it on the written-out robot."""
    t = np.arange(states.batch_size) / 200.0
    robot = RobotModel.default()
    written = RobotModel(parameters_from_dict(combined_dict(helpers, LOAD)))
    a = simulate(robot, t[:200], states[:200], plant_model=robot.with_payload(**LOAD))
    b = simulate(robot, t[:200], states[:200], plant_model=written)
    assert np.abs(a.q - b.q).max() <= 1e-12
    # declared exactly, the feedforward tracks the loaded plant as well as the bare one
    exact = simulate(robot.with_payload(**LOAD), t[:200], states[:200],
                     plant_model=robot.with_payload(**LOAD))
    bare = simulate(robot, t[:200], states[:200])
    assert exact.rms_error.max() <= 2.0 * max(bare.rms_error.max(), 1e-9)
    assert a.rms_error.max() > 100 * exact.rms_error.max()


def test_two_payloads_add_as_one_body():
    """Check the sum of two payloads is the rigid body of both (standard parameters add)."""
    first = payload.Payload.of(**LOAD)
    second = payload.Payload.of(0.5, [-0.05, 0.0, 0.1], [0.001, 0.001, 0.0015])
    both = first + second
    np.testing.assert_allclose(both.standard(), first.standard() + second.standard(),
                               rtol=1e-13)
    assert both.mass == 2.0
    np.testing.assert_allclose(both.com, (1.5 * first.com + 0.5 * second.com) / 2.0)
    assert first + payload.NONE is first and payload.NONE + first is first


@pytest.mark.parametrize('case, needle', [
    ({'mass': -1.0}, 'payload.mass'),
    ({'mass': float('nan')}, 'payload.mass'),
    ({'mass': 1.0, 'com': [0, 0]}, 'payload.com'),
    ({'mass': 1.0, 'com': [0, 0, float('inf')]}, 'payload.com'),
    ({'mass': 1.0, 'inertia': [0.1, 0.1, 0.3]}, 'triangle'),
    ({'mass': 1.0, 'inertia': [-0.1, 0.1, 0.1]}, 'payload.inertia'),
    ({'mass': 1.0, 'inertia': [[0.1, 0.02, 0], [0.0, 0.1, 0], [0, 0, 0.1]]}, 'symmetric'),
    ({'mass': 0.0, 'inertia': [0.1, 0.1, 0.1]}, 'zero mass'),
    ({'mass': 1.0, 'inertia': [1, 2]}, 'payload.inertia'),
])
def test_a_bad_payload_is_refused_naming_it(case, needle):
    """Check each bad value is refused with its name."""
    with pytest.raises(ValueError, match=needle):
        payload.Payload.of(**case)


def test_the_robot_yaml_payload_section(helpers):
    """Check ``payload:`` is read (three moments or a tensor) and refused naming the key."""
    data = helpers.robot_dict()
    data['payload'] = dict(LOAD)
    model = RobotModel(parameters_from_dict(data))
    assert model.payload == payload.Payload.of(**LOAD)
    written = RobotModel(parameters_from_dict(combined_dict(helpers, LOAD)))
    np.testing.assert_allclose(model.parameter_vector(), written.parameter_vector(),
                               rtol=1e-12, atol=1e-15)
    data['payload'] = {'mass': 2.0, 'com': [0, 0, 0.1], 'inertia': [0.01, 0.01, 0.015]}
    assert RobotModel(parameters_from_dict(data)).payload.mass == 2.0
    for bad, key in (({'mass': -2.0}, 'payload.mass'),
                     ({'mass': 1.0, 'com': [0, 0]}, 'payload.com'),
                     ({'mass': 1.0, 'inertai': [1, 1, 1]}, 'payload.inertai'),
                     (3.0, 'payload')):
        data['payload'] = bad
        with pytest.raises(ValueError, match=key):
            parameters_from_dict(data, source='robot.yaml')


def test_a_payload_is_found_from_noise_free_residuals(states):
    """Check the estimate of noise-free residuals along the reference example."""
    robot = RobotModel.default()
    load = payload.Payload.of(**LOAD)
    y, _ = robot.payload_regressor(states)
    residual = y @ load.standard()
    est, found = identification.estimate_payload(robot, y, residual, payload.NONE)
    assert found.payload.mass == pytest.approx(1.5, rel=1e-9)
    np.testing.assert_allclose(found.payload.com, load.com, atol=1e-9)
    assert found.known[:4].all()
    # what the motion does not determine stays at the prior (none)
    assert np.all(found.values[~found.known] == 0.0)


def test_an_inconsistent_estimate_becomes_the_nearest_rigid_body():
    """Check a fit whose raw values break the pseudo-inertia is projected onto a body."""
    from upspru_dynamics.core.least_squares import Fit
    values = payload.Payload.of(**LOAD).standard()
    values[0] = -0.5                            # a negative mass: no rigid body at all
    known = np.ones(10, dtype=bool)
    fit = Fit(values, known, 10, np.eye(10), np.ones(10))
    assert not payload.is_consistent(values)
    found = identification.consistent_payload(fit, np.eye(10) * 1e-6, np.zeros(10),
                                              RobotModel.default().parameters)
    assert not found.as_estimated and payload.is_consistent(found.payload.standard())
    assert math.isfinite(found.payload.com.sum()) and found.payload.mass >= 0.0
    # an inertia no rigid body has: the prior's (none) at the estimated COM instead
    values = payload.Payload.of(**LOAD).standard()
    values[4] = -0.5                            # ixx about A0 negative
    fit = Fit(values, known, 10, np.eye(10), np.ones(10))
    found = identification.consistent_payload(fit, np.eye(10) * 1e-6, np.zeros(10),
                                              RobotModel.default().parameters)
    assert not found.as_estimated and found.payload.mass == 1.5
    np.testing.assert_allclose(found.payload.com, LOAD['com'], rtol=1e-12)
    assert not found.payload.inertia.any()
