"""
dynamics_node's parameter table (no DDS): one source for yaml, descriptors and defaults.

The packaged ``config/dynamics_node.yaml`` must name every parameter of the
table with its default; each rule's check and its allowed text and
descriptor range must say the same thing; the watchdog and the singularity
map take their defaults from the table.
"""

import math
from pathlib import Path

import pytest
from upspru_dynamics.analysis.singularity_map import DEFAULT_THRESHOLDS
from upspru_dynamics.logic.dynamics_node_parameters import DEFAULTS, TABLE
from upspru_dynamics.logic.param_table import Below, dotted, Interval, OneOf, Parameter, Table
from upspru_dynamics.logic.watchdog import WatchdogConfig
import yaml

NODE_YAML = Path(__file__).resolve().parents[2] / 'config' / 'dynamics_node.yaml'


def test_the_packaged_yaml_holds_every_default_of_the_table():
    data = yaml.safe_load(NODE_YAML.read_text())
    (params,) = [v['ros__parameters'] for v in data.values()]
    values = dotted(params)
    assert sorted(values) == sorted(DEFAULTS), 'yaml keys != table names'
    for name, default in DEFAULTS.items():
        assert values[name] == default and type(values[name]) is type(default), name
    assert TABLE.check_all(values) is None


def test_watchdog_and_singularity_map_defaults_are_the_tables():
    cfg = WatchdogConfig()
    assert cfg == WatchdogConfig.from_parameters(DEFAULTS, cfg.joint_limits)
    assert cfg.warn_threshold == DEFAULTS['watchdog.warn_threshold']
    assert cfg.error_threshold == DEFAULTS['watchdog.error_threshold']
    assert cfg.stale_timeout == DEFAULTS['stale_timeout']
    assert cfg.quaternion_tolerance == DEFAULTS['quaternion_tolerance']
    assert DEFAULT_THRESHOLDS == (DEFAULTS['watchdog.warn_threshold'],
                                  DEFAULTS['watchdog.error_threshold'])


def test_watchdog_config_takes_every_parameter_by_name():
    values = dict(DEFAULTS, **{'watchdog.hysteresis': 0.5, 'effort_limit': 2.5,
                               'position_tolerance': 0.0})
    cfg = WatchdogConfig.from_parameters(values, [[0.3, 0.6]] * 4)
    assert (cfg.hysteresis, cfg.effort_limit, cfg.position_tolerance) == (0.5, 2.5, 0.0)


@pytest.mark.parametrize('name, inside, outside', [
    ('max_setpoint_age', [1e-9, 5.0], [0.0, -1.0, math.inf, math.nan]),
    ('quaternion_tolerance', [0.0, 0.4999], [0.5, -1e-9, math.nan]),
    ('watchdog.warn_threshold', [1e-9, 1.0], [0.0, 1.0000001]),
    ('watchdog.error_threshold', [1e-9, 0.999], [0.0, 1.0]),
    ('watchdog.joint_margin', [0.0, 1.0], [-1e-12]),
    ('qos.depth', [1, 1000], [0, -3]),
])
def test_check_and_allowed_text_agree_at_the_ends(name, inside, outside):
    param = TABLE[name]
    for value in inside:
        assert param.check(value) is None, (name, value)
    for value in outside:
        problem = param.check(value)
        assert problem is not None and f"'{name}'" in problem, (name, value)
        assert problem.endswith('allowed: ' + param.allowed)


def test_allowed_texts_come_from_the_rules():
    assert TABLE['watchdog.warn_threshold'].allowed == \
        '(0, 1] and above watchdog.error_threshold'
    assert TABLE['watchdog.error_threshold'].allowed == \
        '(0, 1) and below watchdog.warn_threshold'
    assert TABLE['quaternion_tolerance'].allowed == '[0, 0.5)'
    assert TABLE['max_setpoint_age'].allowed == '> 0'
    assert TABLE['position_tolerance'].allowed == '>= 0'
    assert TABLE['qos.depth'].allowed == '>= 1'
    assert TABLE['sync_policy'].allowed == "'exact' or 'latest'"
    assert TABLE['publish_breakdown'].allowed == 'true or false'


def test_types_are_the_defaults():
    assert TABLE.check_value('effort_limit', 2) is not None          # an int for a float
    assert TABLE.check_value('qos.depth', 10.0) is not None
    assert TABLE.check_value('qos.depth', True) is not None
    assert TABLE.check_value('publish_breakdown', 1) is not None
    assert TABLE.check_value('joint_names', ('a', 'b', 'c', 'd')) is None
    assert TABLE.check_value('joint_names', ['a', 'b', 'b', 'c']) is not None
    assert TABLE.check_value('base_frame', '') is not None
    assert 'unknown' in TABLE.check_value('no_such', 1)


def test_cross_rule_names_the_lower_parameter():
    values = dict(DEFAULTS, **{'watchdog.error_threshold': 0.02})
    problem = TABLE.check_all(values)
    assert problem.startswith("parameter 'watchdog.error_threshold' = 0.02 must be below")
    assert TABLE.check_all(dict(DEFAULTS, **{'watchdog.warn_threshold': 0.004})) is not None


def test_a_table_refuses_bad_defaults_and_ruleless_entries():
    with pytest.raises(ValueError, match="'x'"):
        Parameter('x', 0.0, 'd', Interval(0.0, low_open=True))
    with pytest.raises(ValueError, match='rule'):
        Parameter('y', 1.0, 'd')
    with pytest.raises(ValueError, match='twice'):
        Table([Parameter('a', 'p', 'd', OneOf('p')), Parameter('a', 'p', 'd', OneOf('p'))])
    with pytest.raises(ValueError, match='disagree'):
        Table([Parameter('lo', 2.0, 'd', Interval()), Parameter('hi', 1.0, 'd', Interval())],
              cross=[Below('lo', 'hi')])


def test_descriptors_carry_description_range_and_read_only():
    pytest.importorskip('rcl_interfaces')
    from upspru_dynamics.nodes.node_parameters import descriptor
    desc = descriptor(TABLE['watchdog.warn_threshold'])
    assert desc.description == TABLE['watchdog.warn_threshold'].description
    assert desc.additional_constraints == 'allowed: (0, 1] and above watchdog.error_threshold'
    (rng,) = desc.floating_point_range
    assert (rng.from_value, rng.to_value) == (0.0, 1.0) and not desc.integer_range
    depth = descriptor(TABLE['qos.depth'])
    assert depth.read_only and depth.integer_range[0].from_value == 1
    assert not descriptor(TABLE['sync_policy']).floating_point_range
    for param in TABLE:
        assert descriptor(param).description


def test_markers_rate_and_autostart():
    assert DEFAULTS['markers.rate'] == 20.0 and DEFAULTS['autostart'] is True
    param = TABLE['markers.rate']
    assert param.allowed == '[0, 100]'
    for value in (0.0, 20.0, 100.0):
        assert param.check(value) is None
    for value in (-1e-9, 100.0001, math.nan, math.inf):
        assert "'markers.rate'" in param.check(value)
    assert TABLE['autostart'].read_only and TABLE.check_value('autostart', 1) is not None


def test_an_unknown_name_is_refused_with_the_nearest_known_one():
    assert TABLE.unknown([]) is None and TABLE.unknown(['max_latency', 'qos.depth']) is None
    text = TABLE.unknown(['max_latency', 'max_latncy'])
    assert text.startswith("unknown parameter 'max_latncy' (did you mean 'max_latency'?)")
    text = TABLE.unknown(['watchdog.warn_treshold', 'zzz'])
    assert "parameters 'watchdog.warn_treshold' (did you mean 'watchdog.warn_threshold'?), " \
           "'zzz': not started" in text
    from upspru_dynamics.logic.plant_node_parameters import TABLE as PLANT
    from upspru_dynamics.nodes.demo_setpoints import TABLE as DEMO
    assert "did you mean 'stale_timeout'" in PLANT.unknown(['stale_timout'])
    assert "did you mean 'flow_window'" in DEMO.unknown(['flow_windw'])
