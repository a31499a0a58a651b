"""
The regressor tau = Y pi and the base parameters of this mechanism.

References: ``RobotModel.solve`` (the virtual-work torques, computed another
way) on many robots, the names typed in from doc/interface.md, the standard
parameters worked out here by hand from the YAML values, the kinetic energy
of a platform tensor written out here, and the SVD of stacked regressors.
"""

import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core import regressor as linear
from upspru_dynamics.core.parameters import parameters_from_dict

NAMES = ('platform.mass', 'platform.mx', 'platform.my', 'platform.mz', 'platform.ixx',
         'platform.ixy', 'platform.ixz', 'platform.iyy', 'platform.iyz', 'platform.izz',
         'platform_strut.mass', 'platform_strut.first_moment', 'platform_strut.inertia',
         'base_strut.mass', 'base_strut.first_moment', 'base_strut.inertia', 'rotor_inertia',
         'friction.coulomb0', 'friction.coulomb1', 'friction.coulomb2', 'friction.coulomb3',
         'friction.viscous0', 'friction.viscous1', 'friction.viscous2', 'friction.viscous3')


def model_of(data, source='test'):
    """Return the RobotModel of a robot dict."""
    return RobotModel(parameters_from_dict(data, source=source))


def generic_states(rng, helpers, n, rates=True):
    """Return n generic states (yaw 12-35 deg either sign; random rates unless not ``rates``)."""
    quat = np.array([helpers.euler_quat(*rng.uniform(-0.15, 0.15, 2),
                                        math.radians(rng.uniform(12, 35)) * rng.choice([-1, 1]))
                     for _ in range(n)])
    z = rng.uniform(0.42, 0.5, n)
    zero = np.zeros(n)
    k = 1.0 if rates else 0.0
    return PlatformState(
        position=np.column_stack([zero, zero, z]), orientation=quat,
        linear_velocity=np.column_stack([zero, zero, k * rng.normal(0, 0.1, n)]),
        angular_velocity=k * rng.normal(0, 0.5, (n, 3)),
        linear_acceleration=np.column_stack([zero, zero, k * rng.normal(0, 1, n)]),
        angular_acceleration=k * rng.normal(0, 3, (n, 3)),
        linear_jerk=np.column_stack([zero, zero, rng.normal(0, 5, n)]),
        angular_jerk=rng.normal(0, 10, (n, 3)))


def random_rotation(rng):
    """Return a random rotation matrix (QR of a Gaussian matrix, det +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def random_robot(rng, helpers):
    """Return a robot dict with every parameter perturbed, products of inertia and friction."""
    data = helpers.robot_dict()
    data['gravity'] = float(rng.uniform(9.0, 10.5))
    plat = data['platform']
    plat.pop('solid')
    plat['mass'] = float(2.6 * rng.uniform(0.7, 1.3))
    plat['com'] = rng.uniform(-0.01, 0.01, 3).tolist()
    moments = np.array([0.02, 0.022, 0.04]) * rng.uniform(0.8, 1.2, 3)
    moments[2] = min(moments[2], 0.99 * (moments[0] + moments[1]))
    rot = random_rotation(rng)
    plat['inertia'] = (rot @ np.diag(moments) @ rot.T).tolist()
    for strut, length in (('platform_strut', 0.3), ('base_strut', 0.3)):
        s = data[strut]
        s.pop('solid')
        s['mass'] = float(0.12 * rng.uniform(0.6, 1.4))
        s['com_offset'] = float(rng.uniform(0.08, 0.2))
        transverse = s['mass'] * length ** 2 / 12 * rng.uniform(0.8, 1.2)
        s['inertia'] = [transverse, transverse, float(transverse * 0.01)]
    data['actuator']['rotor_inertia'] = float(rng.uniform(0.5e-6, 3e-6))
    data['actuator']['friction'] = {'coulomb': rng.uniform(0.0, 0.006, 4).tolist(),
                                    'viscous': rng.uniform(0.0, 2e-5, 4).tolist(),
                                    'smoothing': float(rng.uniform(0.5, 2.0))}
    return data


def assert_y_pi_is_tau(model, states, rtol=1e-10):
    """Check Y @ pi == solve().tau for each state and for the batch, relative to |tau|."""
    pi = model.parameter_vector()
    y, names = model.regressor(states)
    assert names == NAMES and y.shape == (states.batch_size, 4, len(NAMES))
    tau = model.solve_batch(states).tau
    scale = np.abs(tau).max(axis=1, keepdims=True)
    assert np.all(np.abs(y @ pi - tau) <= rtol * scale)
    for k in (0, states.batch_size - 1):
        one, _ = model.regressor(states[k])
        assert one.shape == (4, len(NAMES))
        np.testing.assert_allclose(one, y[k], rtol=1e-12, atol=1e-12 * np.abs(one).max())
        sol = model.solve(states[k])
        assert np.all(np.abs(one @ pi - sol.tau) <= rtol * np.abs(sol.tau).max())
    return float((np.abs(y @ pi - tau) / scale).max())


def test_names_are_the_documented_order(model):
    """Check the parameter names and their order."""
    assert linear.PARAMETER_NAMES == NAMES
    assert model.regressor(PlatformState(position=(0, 0, 0.45), orientation=(
        0, 0, math.sin(0.1), math.cos(0.1))))[1] == NAMES


def test_parameter_vector_by_hand(offset_model):
    """Check pi of the offset robot, worked out from its YAML values (doc/model.md §2)."""
    p = offset_model.parameters
    m, rc = 2.597704, np.array([0.012, -0.008, 0.02])
    inertia = np.diag([0.021, 0.025, 0.04]) + m * (rc @ rc * np.eye(3) - np.outer(rc, rc))
    tube = 0.145047 * (3 * (0.011 ** 2 + 0.008 ** 2) + 0.3 ** 2) / 12
    tube_d = 0.099243 * (3 * (0.008 ** 2 + 0.005 ** 2) + 0.3 ** 2) / 12
    expected = [m, *(m * rc), inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1],
                inertia[1, 2], inertia[2, 2],
                0.145047, 0.145047 * 0.11, tube + 0.145047 * 0.11 ** 2,
                0.099243, 0.099243 * 0.13, tube_d + 0.099243 * 0.13 ** 2,
                3.0e-6] + [0.0] * 8
    assert p.platform_mass == m
    np.testing.assert_allclose(offset_model.parameter_vector(), expected, rtol=1e-12, atol=1e-18)


def test_y_pi_equals_tau_on_the_packaged_robots(model, offset_model, skew_model, rng, helpers):
    """Check Y pi == solve().tau <= 1e-10 on the default, offset and skew robots."""
    for robot in (model, offset_model, skew_model):
        assert assert_y_pi_is_tau(robot, generic_states(rng, helpers, 60)) <= 1e-10


def test_y_pi_equals_tau_on_random_robots(rng, helpers):
    """Check Y pi == solve().tau on robots with every parameter perturbed (tensor, friction)."""
    worst = 0.0
    for _ in range(6):
        robot = model_of(random_robot(rng, helpers))
        assert robot.parameters.platform_products.any() and robot.parameters.friction.present
        worst = max(worst, assert_y_pi_is_tau(robot, generic_states(rng, helpers, 40)))
    skew = helpers.skew_robot_dict()
    skew['actuator']['friction'] = {'coulomb': [0.001, 0.002, 0.003, 0.004], 'viscous': 2e-5}
    skew['platform']['inertia'] = [[0.021, 0.0012, -0.002], [0.0012, 0.025, 0.0009],
                                   [-0.002, 0.0009, 0.04]]
    worst = max(worst, assert_y_pi_is_tau(model_of(skew), generic_states(rng, helpers, 40)))
    assert worst <= 1e-10


def test_jerk_does_not_enter(model, rng, helpers):
    """Check Y is the same without the states' jerks (tau does not depend on them)."""
    states = generic_states(rng, helpers, 5)
    y, _ = model.regressor(states)
    no_jerk = PlatformState(position=states.position, orientation=states.orientation,
                            linear_velocity=states.linear_velocity,
                            angular_velocity=states.angular_velocity,
                            linear_acceleration=states.linear_acceleration,
                            angular_acceleration=states.angular_acceleration)
    assert np.array_equal(model.regressor(no_jerk)[0], y)


def test_full_inertia_tensor_in_the_kinetic_energy(helpers, rng):
    """Check products of inertia enter T as 1/2 w^T R dI R^T w (written out here)."""
    base = helpers.robot_dict()
    base['platform'].pop('solid')
    base['platform']['inertia'] = [0.02, 0.022, 0.04]
    tilted = helpers.robot_dict()
    tilted['platform'].pop('solid')
    delta = np.array([[0.0, 0.0015, -0.001], [0.0015, 0.0, 0.002], [-0.001, 0.002, 0.0]])
    tilted['platform']['inertia'] = (np.diag([0.02, 0.022, 0.04]) + delta).tolist()
    plain, full = model_of(base), model_of(tilted)
    diagonal = helpers.robot_dict()
    diagonal['platform'].pop('solid')
    diagonal['platform']['inertia'] = np.diag([0.02, 0.022, 0.04]).tolist()
    states = generic_states(rng, helpers, 8)
    # a diagonal tensor is the three moments, to the bit
    assert np.array_equal(model_of(diagonal).solve_batch(states).flat,
                          plain.solve_batch(states).flat)
    for k in range(8):
        state = states[k]
        xd = np.concatenate([state.linear_velocity[2:], state.angular_velocity])
        energies = []
        for robot in (plain, full):
            jac = robot.solve(state).jacobian
            energies.append(0.5 * robot.transmission * xd @ jac.T @ robot.inertia_matrix(state)
                            @ xd)
        rot = helpers.quat_to_rot(state.orientation)
        w = state.angular_velocity
        assert energies[1] - energies[0] == pytest.approx(0.5 * w @ rot @ delta @ rot.T @ w,
                                                          rel=1e-9, abs=1e-15)
    # and forward dynamics inverts solve with the tensor
    tau = full.solve_batch(states).tau
    back = full.solve_batch(full.forward_dynamics(states, tau)).tau
    np.testing.assert_allclose(back, tau, rtol=1e-9, atol=1e-9 * np.abs(tau).max())


def test_regressor_refuses_bad_states(model, helpers):
    """Check a wrench, a non-unit quaternion and a singular pose are refused, naming them."""
    quat = helpers.euler_quat(0.05, -0.03, math.radians(15))
    with pytest.raises(ValueError, match='external_force'):
        model.regressor(PlatformState(position=(0, 0, 0.45), orientation=quat,
                                      external_force=(0, 0, 1.0)))
    with pytest.raises(ValueError, match='quaternion'):
        model.regressor(PlatformState(position=(0, 0, 0.45), orientation=2.0 * quat))
    with pytest.raises(ValueError, match='singular'):
        model.regressor(PlatformState(position=(0, 0, 0.45), orientation=(0, 0, 0, 1)))
    batch = PlatformState(position=[(0, 0, 0.45)] * 3, orientation=[quat, quat, quat],
                          external_moment=[(0, 0, 0), (0, 0, 0), (0.1, 0, 0)])
    with pytest.raises(ValueError, match=r'row 2'):
        model.regressor(batch)


def stacked(model, rng, helpers, n=300, rates=True):
    """Return Y of n generic states stacked to (4 n, p)."""
    y, _ = model.regressor(generic_states(rng, helpers, n, rates))
    return y.reshape(-1, len(NAMES))


def scaled_singular_values(y):
    """Singular values of y with its non-zero columns scaled to unit norm."""
    norms = np.linalg.norm(y, axis=0)
    y = y[:, norms > 0] / norms[norms > 0]
    return np.linalg.svd(y, compute_uv=False)


def test_structural_relations_of_the_columns(model, skew_model, rng, helpers):
    """Check, written out here: base strut mass inert, strut inertias alike, m_u a point mass."""
    for robot in (model, skew_model):
        y = stacked(robot, rng, helpers, 50)
        col = {name: y[:, k] for k, name in enumerate(NAMES)}
        scale = np.abs(y).max(axis=0)
        assert not col['base_strut.mass'].any()
        assert np.array_equal(col['platform_strut.inertia'], col['base_strut.inertia'])
        a = robot.parameters.platform_points            # m_u at each a_i (a_0 = 0: the central)
        point = 4.0 * col['platform.mass']
        for j, axis in enumerate('xyz'):
            point = point + a[:, j].sum() * col[f'platform.m{axis}']
        for (r, c), name in zip([(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)],
                                ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')):
            point = point + sum(ai @ ai * (r == c) - ai[r] * ai[c] for ai in a) \
                * col[f'platform.{name}']
        assert np.abs(point - col['platform_strut.mass']).max() <= \
            1e-12 * scale[NAMES.index('platform_strut.mass')]


@pytest.mark.parametrize('which', ['default', 'skew', 'random', 'no gravity'])
def test_rank_and_base_combinations(which, model, skew_model, rng, helpers):
    """Check the SVD rank of a stacked regressor, and Y == Y_base combination, per robot."""
    if which == 'default':
        robot = model
    elif which == 'skew':
        robot = skew_model
    elif which == 'random':
        robot = model_of(random_robot(rng, helpers))
    else:
        data = helpers.robot_dict()
        data['gravity'] = 0.0
        robot = model_of(data)
    base = linear.base_parameters(robot)
    expected = 21 if which == 'no gravity' else 22
    assert len(base) == expected == len(base.names) == base.combination.shape[0]
    y = stacked(robot, rng, helpers)
    sv = scaled_singular_values(y)
    nonzero = sv.size                                   # zero columns were left out
    rank = int((sv > 1e-10 * sv[0]).sum())
    assert rank == expected
    assert sv[expected - 1] > 1e-6 * sv[0]              # a clear gap: the rank is not luck
    assert nonzero == expected or sv[expected] < 1e-13 * sv[0]
    y_base = base.reduce(y)
    assert np.all(scaled_singular_values(y_base)[-1] > 1e-6)
    rebuilt = y_base @ base.combination
    assert np.all(np.abs(rebuilt - y) <= 1e-12 * np.abs(y).max(axis=0) + 1e-300)
    pi = robot.parameter_vector()
    tau = y @ pi
    np.testing.assert_allclose(y_base @ base.values(pi), tau, rtol=1e-9,
                               atol=1e-12 * np.abs(tau).max())
    assert 'base_strut.mass' in base.unidentifiable
    assert ('base_strut.first_moment' in base.unidentifiable) == (which == 'no gravity')
    assert base.names[0] == 'platform.mass + 4*platform_strut.mass'


def test_standard_from_base_keeps_the_rest_nominal(skew_model, rng, helpers):
    """Check standard(): the base values are met, the torque follows, the rest stays nominal."""
    base = linear.base_parameters(skew_model)
    nominal = skew_model.parameter_vector()
    target = base.values(nominal) * rng.uniform(0.8, 1.2, len(base))
    pi = base.standard(target, nominal)
    np.testing.assert_allclose(base.values(pi), target, rtol=1e-12)
    others = [k for k in range(len(NAMES)) if k not in base.columns]
    assert np.array_equal(pi[others], nominal[others])
    y, _ = skew_model.regressor(generic_states(rng, helpers, 10))
    np.testing.assert_allclose(y @ pi, base.reduce(y) @ target, rtol=1e-9,
                               atol=1e-12 * np.abs(y @ pi).max())
    with pytest.raises(ValueError):
        base.standard(target[:-1], nominal)


def test_identifiable_on_a_static_log(model, rng, helpers):
    """Check ``identifiable``: at rest only the weights act, friction and inertias are not seen."""
    base = linear.base_parameters(model)
    y = base.reduce(model.regressor(generic_states(rng, helpers, 200, rates=False))[0])
    seen, rank = linear.identifiable(y)
    found = {name for name, ok in zip(base.standard_names, seen) if ok}
    assert found == {'platform.mass', 'platform.mx', 'platform.my', 'platform.mz'}
    assert rank == 5                     # and the struts' first moments as m_u e_u - m_d e_d
    moving, rank = linear.identifiable(base.reduce(model.regressor(
        generic_states(rng, helpers, 200))[0]))
    assert moving.all() and rank == len(base)


@pytest.mark.parametrize('product', ['xy', 'xz', 'yz'])
def test_a_single_product_of_inertia_enters_the_torque(product, rng, helpers):
    """Check Y pi == solve().tau when only one of the three products of inertia is non-zero."""
    data = helpers.robot_dict()
    data['platform'].pop('solid')
    tensor = np.diag([0.021, 0.025, 0.04])
    r, c = {'xy': (0, 1), 'xz': (0, 2), 'yz': (1, 2)}[product]
    tensor[r, c] = tensor[c, r] = 0.003
    data['platform']['inertia'] = tensor.tolist()
    robot = model_of(data)
    assert np.count_nonzero(robot.parameters.platform_products) == 1
    assert assert_y_pi_is_tau(robot, generic_states(rng, helpers, 30)) <= 1e-10
