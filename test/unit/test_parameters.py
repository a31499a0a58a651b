"""
Robot configuration: packaged values against doc/model.md, and bad files refused.

References: doc/model.md §2's tables typed in here and its inertia
formulas for the disc and the tubes; G = 2 pi k / l. Every bad configuration
(missing key, wrong shape, non-finite or non-positive values, coincident
points, unreadable file, invalid YAML) must raise ValueError naming the key.
"""

import dataclasses
import math

import numpy as np
import pytest
from upspru_dynamics import PlatformState, RobotModel
from upspru_dynamics.core.parameters import load_parameters, parameters_from_dict
import yaml


def names_key(message, key):
    """Tell whether every part of a dotted key appears in the message."""
    return all(part in message for part in key.split('.'))


def test_packaged_values_match_model_md(model):
    """Check the default robot against doc/model.md §2 (typed in by hand)."""
    p = model.parameters
    np.testing.assert_allclose(p.base_points, [[0, 0, 0], [0.2, 0, 0], [-0.1, 0.173205, 0],
                                               [-0.1, -0.173205, 0]], atol=1e-12)
    np.testing.assert_allclose(p.platform_points, [[0, 0, 0], [0.175, 0, 0],
                                                   [-0.0875, 0.151554, 0],
                                                   [-0.0875, -0.151554, 0]], atol=1e-12)
    assert p.gravity == 9.81
    assert p.platform_mass == 2.597704
    assert p.platform_strut_mass == 0.145047
    assert p.base_strut_mass == 0.099243
    np.testing.assert_array_equal(p.platform_com, [0, 0, 0])
    assert p.platform_strut_com_offset == 0.15 and p.base_strut_com_offset == 0.15
    assert p.screw_lead == 0.01 and p.reduction_ratio == 1.0 and p.rotor_inertia == 1.0e-6
    np.testing.assert_array_equal(p.joint_limits, [[0.32, 0.58]] * 4)
    assert model.transmission == pytest.approx(2 * math.pi / 0.01, rel=1e-15)


def test_masses_are_aluminium_solids(model):
    """Check doc/model.md's claim: the masses are rho = 2700 kg/m^3 disc and tubes."""
    p, rho = model.parameters, 2700.0
    assert rho * math.pi * 0.175 ** 2 * 0.01 == pytest.approx(p.platform_mass, rel=1e-6)
    assert (rho * math.pi * (0.011 ** 2 - 0.008 ** 2) * 0.3
            == pytest.approx(p.platform_strut_mass, rel=1e-5))
    assert (rho * math.pi * (0.008 ** 2 - 0.005 ** 2) * 0.3
            == pytest.approx(p.base_strut_mass, rel=1e-5))


def test_inertias_from_solids(model):
    """Check the derived inertias against doc/model.md's disc and tube formulas."""
    p = model.parameters
    m, r, t = p.platform_mass, 0.175, 0.01
    np.testing.assert_allclose(p.platform_inertia,
                               [m * (3 * r * r + t * t) / 12] * 2 + [m * r * r / 2], rtol=1e-12)
    for mass, ro, ri, inertia in ((p.platform_strut_mass, 0.011, 0.008, p.platform_strut_inertia),
                                  (p.base_strut_mass, 0.008, 0.005, p.base_strut_inertia)):
        transverse = mass * (3 * (ro ** 2 + ri ** 2) + 0.3 ** 2) / 12
        np.testing.assert_allclose(inertia, [transverse, transverse, mass * (ro ** 2 + ri ** 2)
                                             / 2], rtol=1e-12)


def test_from_yaml_equals_default(helpers, model):
    """Check RobotModel.from_yaml(config/robot.yaml) gives the default parameters."""
    other = RobotModel.from_yaml(helpers.ROBOT_YAML)
    for field in dataclasses.fields(model.parameters):
        if field.name == 'source':
            continue
        np.testing.assert_array_equal(getattr(other.parameters, field.name),
                                      getattr(model.parameters, field.name), err_msg=field.name)


def test_parameters_are_immutable(model):
    """Check the parameters are frozen and their arrays read-only."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.parameters.platform_mass = 1.0
    with pytest.raises(ValueError):
        model.parameters.base_points[1, 0] = 0.3


def test_explicit_inertia_and_changed_values_take_effect(helpers, tmp_path, model):
    """Check a modified YAML: explicit inertia is used; lead and rotor change G and rotor tau."""
    data = helpers.robot_dict()
    data['platform'].pop('solid')
    data['platform']['inertia'] = [0.02, 0.03, 0.045]
    data['actuator']['screw_lead'] = 0.02
    data['actuator']['rotor_inertia'] = 2.0e-6
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(data))
    other = RobotModel.from_yaml(path)
    np.testing.assert_array_equal(other.parameters.platform_inertia, [0.02, 0.03, 0.045])
    assert other.transmission == pytest.approx(model.transmission / 2, rel=1e-15)
    state = PlatformState(position=(0, 0, 0.45), orientation=(0, 0, math.sin(0.1), math.cos(0.1)),
                          linear_acceleration=(0, 0, 1.0))
    # rotor torque J_m G qdd: twice J_m, half G
    np.testing.assert_allclose(other.solve(state).tau_parts['rotor']['acceleration'],
                               model.solve(state).tau_parts['rotor']['acceleration'], rtol=1e-12)


def _holder(data, path):
    """Return the dict holding the dotted key ``path`` of ``data``, and the key's last part."""
    *parents, leaf = path.split('.')
    for part in parents:
        data = data[part]
    return data, leaf


def _set(path, value):
    """Return a mutation that sets a dotted key of the robot dict."""
    def mutate(data):
        node, leaf = _holder(data, path)
        node[leaf] = value
    return mutate


def _drop(path):
    """Return a mutation that deletes a dotted key of the robot dict."""
    def mutate(data):
        node, leaf = _holder(data, path)
        del node[leaf]
    return mutate


def _explicit_platform_inertia(value):
    def mutate(data):
        data['platform'].pop('solid')
        data['platform']['inertia'] = value
    return mutate


BASE = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [-0.1, 0.173205, 0.0], [-0.1, -0.173205, 0.0]]

BAD = {
    # name: (mutation, key the message must name)
    'missing gravity': (_drop('gravity'), 'gravity'),
    'missing base points': (_drop('geometry.base_points'), 'geometry.base_points'),
    'missing platform points': (_drop('geometry.platform_points'), 'geometry.platform_points'),
    'missing platform mass': (_drop('platform.mass'), 'platform.mass'),
    'missing platform com': (_drop('platform.com'), 'platform.com'),
    'missing platform solid': (_drop('platform.solid'), 'platform.solid'),
    'missing strut mass': (_drop('platform_strut.mass'), 'platform_strut.mass'),
    'missing strut com offset': (_drop('base_strut.com_offset'), 'base_strut.com_offset'),
    'missing tube radius': (_drop('base_strut.solid.outer_radius'),
                            'base_strut.solid.outer_radius'),
    'missing screw lead': (_drop('actuator.screw_lead'), 'actuator.screw_lead'),
    'missing reduction': (_drop('actuator.reduction_ratio'), 'actuator.reduction_ratio'),
    'missing rotor inertia': (_drop('actuator.rotor_inertia'), 'actuator.rotor_inertia'),
    'missing joint limits': (_drop('actuator.joint_limits'), 'actuator.joint_limits'),
    'missing actuator': (_drop('actuator'), 'actuator'),
    'base points 3 rows': (_set('geometry.base_points', BASE[:3]), 'geometry.base_points'),
    'base points 2 columns': (_set('geometry.base_points', [b[:2] for b in BASE]),
                              'geometry.base_points'),
    'platform points flat': (_set('geometry.platform_points', [0.0] * 12),
                             'geometry.platform_points'),
    'com of 2': (_set('platform.com', [0.0, 0.0]), 'platform.com'),
    'joint limits 4x3': (_set('actuator.joint_limits', [[0.3, 0.5, 0.6]] * 4),
                         'actuator.joint_limits'),
    'inertia of 2': (_explicit_platform_inertia([0.02, 0.03]), 'platform.inertia'),
    'points not numbers': (_set('geometry.base_points', 'here'), 'geometry.base_points'),
    'nan mass': (_set('platform.mass', float('nan')), 'platform.mass'),
    'inf mass': (_set('base_strut.mass', float('inf')), 'base_strut.mass'),
    'zero mass': (_set('platform.mass', 0.0), 'platform.mass'),
    'negative strut mass': (_set('platform_strut.mass', -0.1), 'platform_strut.mass'),
    'string mass': (_set('platform.mass', 'heavy'), 'platform.mass'),
    'zero inertia': (_explicit_platform_inertia([0.02, 0.03, 0.0]), 'platform.inertia'),
    'negative inertia': (_explicit_platform_inertia([-0.02, 0.03, 0.04]), 'platform.inertia'),
    'nan inertia': (_explicit_platform_inertia([0.02, float('nan'), 0.04]), 'platform.inertia'),
    'negative tube radius': (_set('platform_strut.solid.outer_radius', -0.011),
                             'platform_strut.solid.outer_radius'),
    'zero disc radius': (_set('platform.solid.radius', 0.0), 'platform.solid.radius'),
    'nan com': (_set('platform.com', [0.0, float('nan'), 0.0]), 'platform.com'),
    'inf base point': (_set('geometry.base_points',
                            [BASE[0], [float('inf'), 0, 0]] + BASE[2:]), 'geometry.base_points'),
    'zero screw lead': (_set('actuator.screw_lead', 0.0), 'actuator.screw_lead'),
    'negative screw lead': (_set('actuator.screw_lead', -0.01), 'actuator.screw_lead'),
    'nan screw lead': (_set('actuator.screw_lead', float('nan')), 'actuator.screw_lead'),
    'zero reduction': (_set('actuator.reduction_ratio', 0.0), 'actuator.reduction_ratio'),
    'negative rotor inertia': (_set('actuator.rotor_inertia', -1e-6), 'actuator.rotor_inertia'),
    'nan gravity': (_set('gravity', float('nan')), 'gravity'),
    'coincident base points': (_set('geometry.base_points', [BASE[0], BASE[1], BASE[1], BASE[3]]),
                               'geometry.base_points'),
    'coincident platform points': (_set('geometry.platform_points',
                                        [[0, 0, 0], [0.175, 0, 0], [0.175, 0, 0],
                                         [-0.0875, -0.151554, 0]]), 'geometry.platform_points'),
    'inverted joint limits': (_set('actuator.joint_limits', [[0.58, 0.32]] * 4),
                              'actuator.joint_limits'),
    'b0 above the origin': (_set('geometry.base_points', [[0, 0, 0.05]] + BASE[1:]),
                            'geometry.base_points'),
    'b0 off the z axis': (_set('geometry.base_points', [[0.01, 0, 0]] + BASE[1:]),
                          'geometry.base_points'),
}


def assert_refused_naming(helpers, tmp_path, mutate, key):
    """Check the robot dict changed by ``mutate`` is refused naming ``key``, as dict and file."""
    data = helpers.robot_dict()
    mutate(data)
    with pytest.raises(ValueError) as err:
        parameters_from_dict(data, source='bad-robot')
    assert names_key(str(err.value), key), str(err.value)
    path = tmp_path / 'bad_robot.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError) as err:
        RobotModel.from_yaml(path)
    assert names_key(str(err.value), key), str(err.value)
    assert 'bad_robot.yaml' in str(err.value)


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_configuration_names_the_key(helpers, tmp_path, case):
    """Check a bad robot description raises ValueError naming the key (dict and file)."""
    assert_refused_naming(helpers, tmp_path, *BAD[case])


def test_yaml_special_floats_are_refused(helpers, tmp_path):
    """Check .nan / .inf / -.inf written in the YAML itself are refused, naming the key."""
    text = helpers.ROBOT_YAML.read_text()
    for old, new, key in (('mass: 2.597704', 'mass: .nan', 'platform.mass'),
                          ('screw_lead: 0.01', 'screw_lead: -.inf', 'actuator.screw_lead'),
                          ('rotor_inertia: 1.0e-6', 'rotor_inertia: .inf',
                           'actuator.rotor_inertia')):
        assert old in text
        path = tmp_path / 'special.yaml'
        path.write_text(text.replace(old, new))
        with pytest.raises(ValueError) as err:
            load_parameters(path)
        assert names_key(str(err.value), key), str(err.value)


def test_unreadable_file(tmp_path):
    """Check a missing file and a directory give ValueError naming the path."""
    for path in (tmp_path / 'nope.yaml', tmp_path):
        with pytest.raises(ValueError) as err:
            RobotModel.from_yaml(path)
        assert str(path) in str(err.value)
        with pytest.raises(ValueError):
            load_parameters(str(path))


@pytest.mark.parametrize('text', ['gravity: [9.81\n', 'geometry: {base_points: [1, 2}\n',
                                  'a: b: c\n', '\tgravity: 9.81\n'])
def test_invalid_yaml(tmp_path, text):
    """Check text that is not YAML gives ValueError naming the file."""
    path = tmp_path / 'broken.yaml'
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        RobotModel.from_yaml(path)
    assert 'broken.yaml' in str(err.value)


@pytest.mark.parametrize('text', ['', '- 1\n- 2\n', '42\n', 'just a string\n'])
def test_yaml_that_is_not_a_mapping(tmp_path, text):
    """Check an empty file or a non-mapping top level gives ValueError."""
    path = tmp_path / 'flat.yaml'
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        load_parameters(path)
    assert 'flat.yaml' in str(err.value)


def _friction(value):
    """Return a mutation that sets ``actuator.friction``."""
    def mutate(data):
        data['actuator']['friction'] = value
    return mutate


def _add_key(path, value=1.0):
    """Return a mutation that adds a (misspelt) key at a dotted path of the robot dict."""
    return _set(path, value)


TENSOR = [[0.02, 0.001, 0.0], [0.001, 0.022, 0.0], [0.0, 0.0, 0.04]]

BAD_NEW = {
    # name: (mutation, key the message must name)
    'negative coulomb': (_friction({'coulomb': [0.003, -0.001, 0.003, 0.003]}),
                         'actuator.friction.coulomb'),
    'negative coulomb number': (_friction({'coulomb': -0.001}), 'actuator.friction.coulomb'),
    'nan viscous': (_friction({'viscous': [1e-5, float('nan'), 1e-5, 1e-5]}),
                    'actuator.friction.viscous'),
    'inf viscous': (_friction({'viscous': float('inf')}), 'actuator.friction.viscous'),
    'three coulombs': (_friction({'coulomb': [0.003, 0.003, 0.003]}),
                       'actuator.friction.coulomb'),
    'string viscous': (_friction({'viscous': 'sticky'}), 'actuator.friction.viscous'),
    'bool coulomb': (_friction({'coulomb': True}), 'actuator.friction.coulomb'),
    'zero smoothing': (_friction({'coulomb': 0.003, 'smoothing': 0.0}),
                       'actuator.friction.smoothing'),
    'negative smoothing': (_friction({'smoothing': -1.0}), 'actuator.friction.smoothing'),
    'nan smoothing': (_friction({'smoothing': float('nan')}), 'actuator.friction.smoothing'),
    'friction not a mapping': (_friction([0.003, 1e-5]), 'actuator.friction'),
    'friction typo': (_friction({'coulomb': 0.003, 'viscos': 1e-5}),
                      'actuator.friction.viscos'),
    'non-symmetric tensor': (_explicit_platform_inertia(
        [[0.02, 0.001, 0.0], [0.0, 0.022, 0.0], [0.0, 0.0, 0.04]]), 'platform.inertia'),
    'indefinite tensor': (_explicit_platform_inertia(
        [[0.02, 0.03, 0.0], [0.03, 0.022, 0.0], [0.0, 0.0, 0.04]]), 'platform.inertia'),
    'tensor off the triangle inequality': (_explicit_platform_inertia(
        [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.04]]), 'platform.inertia'),
    'nan tensor': (_explicit_platform_inertia(
        [[0.02, 0.0, 0.0], [0.0, float('nan'), 0.0], [0.0, 0.0, 0.04]]), 'platform.inertia'),
    'tensor 2x3': (_explicit_platform_inertia([[0.02, 0.0, 0.0], [0.0, 0.02, 0.0]]),
                   'platform.inertia'),
    'strut tensor': (_set('platform_strut.inertia', TENSOR), 'platform_strut.inertia'),
    'unknown top key': (_add_key('gravty', 9.81), 'gravty'),
    'unknown actuator key': (_add_key('actuator.rotor_inertai', 1e-6),
                             'actuator.rotor_inertai'),
    'unknown platform key': (_add_key('platform.colour', 'red'), 'platform.colour'),
    'unknown solid key': (_add_key('base_strut.solid.diameter', 0.01),
                          'base_strut.solid.diameter'),
    'unknown geometry key': (_add_key('geometry.base_point', BASE), 'geometry.base_point'),
}


@pytest.mark.parametrize('case', sorted(BAD_NEW))
def test_bad_friction_tensor_and_unknown_keys_name_the_key(helpers, tmp_path, case):
    """Check friction values, inertia tensors and unknown keys are refused naming the key."""
    assert_refused_naming(helpers, tmp_path, *BAD_NEW[case])


@pytest.mark.parametrize('path, known', [
    ('gravty', 'gravity, geometry, platform, platform_strut, base_strut, actuator'),
    ('actuator.rotor_inertai', 'screw_lead, reduction_ratio, rotor_inertia, joint_limits, '
                               'friction'),
    ('actuator.friction.smoothness', 'coulomb, viscous, smoothing'),
    ('platform.solid.radus', 'shape, radius, thickness'),
])
def test_unknown_key_lists_the_known_ones(helpers, path, known):
    """Check an unknown key's message names it in full and lists the keys known there."""
    data = helpers.robot_dict()
    if path.startswith('actuator.friction'):
        data['actuator']['friction'] = {}
    _add_key(path)(data)
    with pytest.raises(ValueError) as err:
        parameters_from_dict(data, source='typo')
    message = str(err.value)
    assert f'typo: {path}: unknown key' in message, message
    assert known in message, message


def test_friction_and_tensor_are_read(helpers):
    """Check a friction block and a full tensor are read as given (lists, numbers, defaults)."""
    data = helpers.robot_dict()
    data['platform'].pop('solid')
    data['platform']['inertia'] = TENSOR
    data['actuator']['friction'] = {'coulomb': [0.004, 0.003, 0.005, 0.0035], 'viscous': 1e-5,
                                    'smoothing': 0.5}
    p = parameters_from_dict(data)
    np.testing.assert_array_equal(p.platform_inertia_tensor, TENSOR)
    np.testing.assert_array_equal(p.platform_inertia, [0.02, 0.022, 0.04])
    np.testing.assert_array_equal(p.platform_products, [0.001, 0.0, 0.0])
    np.testing.assert_array_equal(p.friction.coulomb, [0.004, 0.003, 0.005, 0.0035])
    np.testing.assert_array_equal(p.friction.viscous, [1e-5] * 4)
    assert p.friction.smoothing == 0.5 and p.friction.present
    data['actuator']['friction'] = None              # `friction:` with nothing under it
    assert not parameters_from_dict(data).friction.present


def test_example_true_robot_differs_as_it_says(helpers, model):
    """Check config/robot.example-true.yaml: +20 % platform, COM off, J_m x1.5, friction."""
    path = helpers.ROBOT_YAML.parent / 'robot.example-true.yaml'
    assert 'EXAMPLE' in path.read_text().splitlines()[0]
    true, nominal = load_parameters(path), model.parameters
    assert true.platform_mass == pytest.approx(1.2 * nominal.platform_mass, rel=1e-12)
    assert 1e-3 <= np.linalg.norm(true.platform_com) <= 1e-2
    assert true.rotor_inertia == pytest.approx(1.5 * nominal.rotor_inertia, rel=1e-12)
    assert np.all((true.friction.coulomb >= 0.003) & (true.friction.coulomb <= 0.005))
    assert len(set(true.friction.coulomb.tolist())) == 4
    assert np.all((true.friction.viscous > 5e-6) & (true.friction.viscous < 2e-5))
    for name in ('base_points', 'platform_points', 'joint_limits', 'platform_strut_inertia',
                 'base_strut_inertia'):
        np.testing.assert_array_equal(getattr(true, name), getattr(nominal, name))
