"""plant_node's parameter table: doc/interface.md's defaults, config/plant_node.yaml, checks."""

import math
from pathlib import Path

import pytest
from upspru_dynamics.core.trajectory import euler_to_quaternion
from upspru_dynamics.logic import plant_node_parameters as params
from upspru_dynamics.logic.param_table import dotted
import yaml

REPO = Path(__file__).resolve().parents[2]


def test_defaults_are_the_interface_ones_and_the_yaml_repeats_them():
    quat = euler_to_quaternion(math.radians(-5), math.radians(5), math.radians(10))
    expected = {'model_file': '', 'drive.torque_limit': 1.0, 'use_feedforward': True,
                'max_gap': 0.5, 'max_hold': 1.5e-3,
                'joint_names': ['act0', 'act1', 'act2', 'act3'],
                'base_frame': 'base', 'diagnostics_rate': 10.0, 'drive.kp': 0.09,
                'drive.kd': 6.6e-4, 'noise.position': 0.0, 'noise.velocity': 0.0,
                'noise.effort': 0.0, 'noise.seed': 0, 'markers.rate': 20.0,
                'autostart': True}
    for name, value in expected.items():
        assert params.DEFAULTS[name] == value, name
    assert params.DEFAULTS['initial_pose'] == pytest.approx([0.38, *quat], abs=1e-15)
    packaged = yaml.safe_load((REPO / 'config' / 'plant_node.yaml').read_text())
    assert dotted(packaged['/**']['ros__parameters']) == params.DEFAULTS
    for param in params.TABLE:
        assert param.description and param.allowed
        assert params.TABLE.check_value(param.name, param.default) is None


@pytest.mark.parametrize('name, value', [
    ('drive.kp', -0.1), ('drive.kd', math.nan), ('drive.torque_limit', 0.0),
    ('drive.torque_limit', math.inf), ('max_gap', 0.0), ('max_hold', 0.0),
    ('diagnostics_rate', -1.0),
    ('use_feedforward', 1), ('joint_names', ['a', 'b', 'c']), ('base_frame', ''),
    ('initial_pose', [0.4, 0.0, 0.0, 0.0]), ('initial_pose', [0.4, 0.0, 0.0, 0.6, 0.6]),
    ('initial_pose', [math.nan, 0.0, 0.0, 0.0, 1.0]), ('drive.kp', 1),
    ('noise.position', -1e-6), ('noise.velocity', math.inf), ('noise.effort', -1.0),
    ('noise.seed', -1), ('noise.seed', 1.5), ('markers.rate', 100.5), ('markers.rate', -1.0),
    ('autostart', 'yes'),
])
def test_invalid_values_are_named_with_their_range(name, value):
    problem = params.TABLE.check_value(name, value)
    assert problem is not None and f"'{name}'" in problem
    assert 'allowed: ' + params.TABLE[name].allowed in problem
