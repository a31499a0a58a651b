"""YAML 1.2 floats in every YAML file of the package (robot model, node thresholds)."""

from pathlib import Path

import pytest
from upspru_dynamics.core.parameters import load_parameters
from upspru_dynamics.core.yaml12 import load_yaml
import yaml

ROBOT_YAML = Path(__file__).resolve().parents[2] / 'config' / 'robot.yaml'


@pytest.mark.parametrize('text, value', [
    ('1e-6', 1e-6), ('1.0e6', 1e6), ('2.5E+3', 2500.0), ('-3e2', -300.0), ('+12e-2', 0.12),
    ('.5', 0.5), ('5.', 5.0), ('1_000.5', 1000.5), ('1.5', 1.5)])
def test_floats_of_yaml_1_2(text, value):
    loaded = load_yaml(f'x: {text}')['x']
    assert type(loaded) is float and loaded == value


@pytest.mark.parametrize('text, value', [('1', 1), ('-7', -7), ('true', True), ('null', None),
                                         ('1e', '1e'), ('e5', 'e5'), ('1.2.3', '1.2.3'),
                                         ("'1e-6'", '1e-6')])
def test_other_scalars_unchanged(text, value):
    loaded = load_yaml(f'x: {text}')['x']
    assert type(loaded) is type(value) and loaded == value


def test_pyyaml_safe_loader_left_alone():
    assert yaml.safe_load('x: 1e-6')['x'] == '1e-6'     # the bug the helper exists for


def test_robot_yaml_with_exponent_floats(tmp_path):
    text = ROBOT_YAML.read_text().replace('rotor_inertia: 1.0e-6', 'rotor_inertia: 2e-6')
    assert 'rotor_inertia: 2e-6' in text
    path = tmp_path / 'robot.yaml'
    path.write_text(text.replace('gravity: 9.81', 'gravity: 981e-2'))
    params = load_parameters(path)
    assert params.rotor_inertia == 2e-6 and params.gravity == 9.81


def test_node_thresholds_with_exponent_floats(tmp_path):
    from upspru_dynamics.analysis.singularity_map import watchdog_thresholds
    path = tmp_path / 'node.yaml'
    path.write_text('dynamics_node:\n  ros__parameters:\n    watchdog:\n'
                    '      warn_threshold: 1e-2\n      error_threshold: 4e-3\n')
    assert watchdog_thresholds(path)[:2] == (0.01, 0.004)


def test_unreadable_robot_file_named(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_bytes(b'\xff\xfe gravity')
    with pytest.raises(ValueError, match='cannot read robot model file: cannot decode') as info:
        load_parameters(path)
    assert str(path) in str(info.value)
