"""
Tie doc/ to the code, so that the documentation cannot drift silently.

Each test reads names from the code's own tables (parameters, CLI parser,
CSV columns, status keys, robot YAML, precomputed constants) and looks for
them in doc/model.md or doc/interface.md. Only the node-parameter test needs
ROS (rcl_interfaces); it is skipped without it.
"""

import math
from pathlib import Path
import re

from upspru_dynamics.analysis import columns
from upspru_dynamics.analysis.cli import build_parser
from upspru_dynamics.core import csv_table
from upspru_dynamics.core.dynamics import BODIES, CAUSES
from upspru_dynamics.core.kinematics import LimbRates
from upspru_dynamics.core.model import Constants
from upspru_dynamics.logic.dynamics_node_parameters import TABLE as DYNAMICS_TABLE
from upspru_dynamics.logic.param_table import dotted
from upspru_dynamics.logic.plant_node_parameters import TABLE as PLANT_TABLE
from upspru_dynamics.logic.serving import status_values
from upspru_dynamics.logic.watchdog import Watchdog
from upspru_dynamics.nodes.dynamics_node import OUTPUTS
import yaml

REPO = Path(__file__).resolve().parents[2]
MODEL = (REPO / 'doc' / 'model.md').read_text()
INTERFACE = (REPO / 'doc' / 'interface.md').read_text()

#: doc/model.md keeps its section numbers (code cites "doc/model.md §5").
MODEL_SECTIONS = ('Mechanism and frames', 'Parameters', 'Kinematics', 'Singularity',
                  'Inverse rigid-body dynamics', 'Power and energy', 'Identities',
                  'Reference example', 'Closing the loop', 'Friction', 'The user',
                  'The payload', 'Designing the robot')
#: doc/interface.md keeps its headings (code cites them).
INTERFACE_HEADINGS = ('## Package', '## Core API (Python)',
                      '### Closing the loop (forward kinematics and dynamics)',
                      '## Command line', '## Node `dynamics_node`', '## Node `plant_node`')


def section(text, heading):
    """Text from ``heading`` (a line) to the next heading of the same or a higher level."""
    level = heading.split(' ', 1)[0]
    start = text.index('\n' + heading + '\n') + 1
    ends = [m.start() for m in re.finditer(r'\n#{1,%d} ' % len(level), text[start + 1:])]
    return text[start:start + 1 + ends[0]] if ends else text[start:]


def documented_defaults():
    """Node-parameter table of doc/interface.md: name -> default (first `literal` of its cell)."""
    table = {}
    node = section(INTERFACE, '## Node `dynamics_node`')
    for name, cell in re.findall(r'^\| `([a-z_.]+)` \| ([^|\n]*)\|', node, re.M):
        literal = re.search(r'`([^`]*)`', cell)
        if literal:
            table[name] = yaml.safe_load(literal.group(1))
    return table


def same_value(doc, code):
    """Whether a documented default equals the code's (numbers by value)."""
    if isinstance(code, bool) or isinstance(doc, bool):
        return doc is code
    if isinstance(code, (int, float)):
        return isinstance(doc, (int, float)) and math.isclose(doc, code, rel_tol=1e-12)
    return doc == code


def test_model_md_keeps_the_section_numbers():
    """Check '## 1. Mechanism and frames' .. '## 11. The user's robot', in order."""
    found = re.findall(r'^## (\d+)\. (.+)$', MODEL, re.M)
    assert [int(n) for n, _ in found] == list(range(1, len(MODEL_SECTIONS) + 1))
    for (_, title), expected in zip(found, MODEL_SECTIONS):
        assert title.startswith(expected), (title, expected)


def test_interface_md_keeps_the_headings():
    """Check the headings that references are rewritten to."""
    lines = INTERFACE.splitlines()
    for heading in INTERFACE_HEADINGS:
        assert heading in lines, heading


def test_code_references_to_doc_resolve():
    """Check every 'doc/model.md §n' in the code names a section that exists."""
    paths = [p for d in ('upspru_dynamics', 'msg_adapters', 'test', 'bench', 'launch')
             for p in (REPO / d).rglob('*.py')] + list(REPO.glob('*.py'))
    for path in paths:
        for number in re.findall(r'doc/model\.md §(\d+)', path.read_text()):
            assert 1 <= int(number) <= len(MODEL_SECTIONS), (path, number)


def test_no_reference_to_the_external_spec_files():
    """Check no file cites what is not in the repository (reference files, issue numbers)."""
    spec = re.compile('MODEL' r'\.md|INTERFACE' r'\.md|design' r' card|the' r' spec\b'
                      r'|\b[Ii]ssues? #?\d')
    paths = [p for d in ('upspru_dynamics', 'msg_adapters', 'test', 'bench', 'launch', 'config',
                         'devkit', 'doc')
             for p in (REPO / d).rglob('*') if p.suffix in ('.py', '.yaml', '.md')]
    paths += [p for p in REPO.glob('*') if p.suffix in ('.py', '.md', '.cfg', '.xml', '.txt')]
    paths.append(REPO / 'Makefile')
    for path in paths:
        if path.is_file():
            assert not spec.search(path.read_text()), path


def test_every_node_parameter_is_documented_with_its_default():
    """Check each entry of dynamics_node's parameter table is in the doc with its default."""
    table = documented_defaults()
    for param in DYNAMICS_TABLE:
        assert param.name in table, f'{param.name} is not in doc/interface.md'
        assert same_value(table[param.name], param.default), \
            (param.name, table[param.name], param.default)


def test_every_plant_parameter_is_documented():
    """Check each entry of plant_node's parameter table is named in its section."""
    plant = section(INTERFACE, '## Node `plant_node`')
    for param in PLANT_TABLE:
        assert f'`{param.name}`' in plant, f'{param.name} is not in doc/interface.md'


def test_packaged_node_yaml_agrees_with_the_doc():
    """Check each key of config/dynamics_node.yaml is documented with the same default."""
    data = yaml.safe_load((REPO / 'config' / 'dynamics_node.yaml').read_text())
    table = documented_defaults()
    for name, value in dotted(data['/**']['ros__parameters']).items():
        assert name in table, f'{name} is not in doc/interface.md'
        assert same_value(table[name], value), (name, table[name], value)


def test_every_cli_subcommand_and_option_is_documented():
    """Check each subcommand has its '### `name`' section naming each of its options."""
    cli = section(INTERFACE, '## Command line')
    for name, parser in build_parser().subcommands.items():
        text = section(cli, f'### `{name}`')
        for action in parser.options:
            if action.option_strings:
                assert any(opt in text for opt in action.option_strings), \
                    (name, action.option_strings)


def test_csv_columns_are_documented():
    """Check the setpoint columns, and the result CSV's groups, nesting and count."""
    text = ' '.join(section(INTERFACE, '### CSV columns').split())
    assert ', '.join(csv_table.SETPOINT_REQUIRED) in text
    assert ', '.join(csv_table.SETPOINT_OPTIONAL) in text
    assert f'{len(columns.RESULT)} columns' in text
    assert ', '.join(f'{name}{{i}}' for name in columns.PER_ACTUATOR) in text
    assert ', '.join(f'`{b}`' for b in BODIES) in text
    assert ', '.join(f'`{c}`' for c in CAUSES) in text
    for name in ('t', 'tau_{body}_{cause}_{i}', 'power_{body}_{cause}_{i}',
                 columns.RESULT[-2], columns.RESULT[-1]):
        assert f'`{name}' in text, name
    assert columns.RESULT[:3] == ('t', 'q0', 'qd0')


def test_status_keys_are_documented():
    """Check every key of the watchdog's status appears in the node section."""
    node = section(INTERFACE, '## Node `dynamics_node`')
    for key, _ in Watchdog().key_values():
        assert f'`{key}`' in node, key


def test_robot_yaml_keys_and_values_are_documented():
    """Check each key of config/robot.yaml is named in doc/model.md, and each number given."""
    data = dotted(yaml.safe_load((REPO / 'config' / 'robot.yaml').read_text()))
    numbers = {abs(float(x)) for x in re.findall(r'\d+(?:\.\d+)?(?:[eE][-+]?\d+)?', MODEL)}
    for key, value in data.items():
        parts = key.split('.')
        assert f'`{key}`' in MODEL or (len(parts) > 2 and f'`{parts[-1]}`' in MODEL
                                       and f'`{parts[-2]}`' in MODEL), key
        for x in (value if isinstance(value, list) else [value]):
            for v in (x if isinstance(x, list) else [x]):
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    assert abs(v) in numbers, (key, v)


def test_precomputed_constants_and_limb_rates_are_documented():
    """Check each constant of model._precompute and each LimbRates field is named in model.md."""
    for name in Constants.__slots__ + LimbRates.__slots__:
        assert f'`{name}`' in MODEL, name


def test_no_check_markers_left():
    """Check every section of doc/ was checked against the code (no '<!-- check' left)."""
    for path in (REPO / 'doc').glob('*.md'):
        assert '<!-- check' not in path.read_text(), path


def test_every_dynamics_node_topic_is_documented():
    """Check each topic the node creates (publisher or subscription) is in its section."""
    source = ''.join((REPO / 'upspru_dynamics' / 'nodes' / name).read_text()
                     for name in ('dynamics_node.py', 'managed.py'))
    topics = set(re.findall(r"\(\w+,\s+'((?:setpoint|actuator|trajectory|platform)/\w+|"
                            r"joint_states|/diagnostics)'", source))
    assert len(topics) >= 14, sorted(topics)
    node = section(INTERFACE, '## Node `dynamics_node`')
    for topic in topics:
        assert f'| `{topic}` |' in node, topic


def test_every_dynamics_node_status_key_is_documented():
    """Check the keys the node adds to the watchdog's (and each *_publishers) are documented."""
    source = (REPO / 'upspru_dynamics' / 'nodes' / 'dynamics_node.py').read_text()
    watchdog = Watchdog()
    values = status_values(watchdog, late=0, partial_sets=0, joint_states_received=0, gaps=[],
                           dds_lost=0, lean=True, publishers=[], subscribers=[],
                           lifecycle_state='active', inactive=0, node='/dynamics_node')
    keys = [key for key, _ in values[len(watchdog.key_values()):]]
    assert 'partial_sets' in keys and 'dds_messages_lost' in keys, keys
    topics = re.findall(r"\(\w+, '(?:setpoint|trajectory)/(\w+)', [\w.(]", source)
    topics += ['joint_states']
    node = section(INTERFACE, '## Node `dynamics_node`')
    outputs = [f"{topic.replace('/', '_')}_subscribers" for _, topic in OUTPUTS]
    assert 'actuator_command_subscribers' in outputs and len(outputs) >= 6, outputs
    for key in keys + [f'{name}_publishers' for name in topics] + outputs:
        assert f'`{key}`' in node, key


def test_every_plant_status_key_is_documented():
    """Check each key of plant_node's status (its server's status builder) is documented."""
    source = (REPO / 'upspru_dynamics' / 'logic' / 'plant_server.py').read_text()
    body = source[source.index('def key_values'):]
    keys = re.findall(r"^\s+\('(\w+)', ", body[:body.index(']')], re.M)
    assert len(keys) >= 12, keys
    plant = section(INTERFACE, '## Node `plant_node`')
    for key in keys:
        assert f'`{key}`' in plant, key


def test_plant_parameter_defaults_are_documented():
    """Check plant_node's documented defaults (first literal of the cell) equal the table's."""
    plant = section(INTERFACE, '## Node `plant_node`')
    rows = dict(re.findall(r'^\| `([a-z_.]+)` \| ([^|\n]*)\|', plant, re.M))
    for param in PLANT_TABLE:
        literal = re.search(r'`([^`]*)`', rows.get(param.name, ''))
        if param.name in ('model_file', 'initial_pose') or literal is None:
            continue
        assert same_value(yaml.safe_load(literal.group(1)), param.default), param.name


def test_integration_parameters_are_documented_with_their_defaults():
    """Check the three integration parameters are in the table with their defaults."""
    table = documented_defaults()
    for name in ('publish_effort_command', 'max_trajectory_points', 'measured_state.max_rate'):
        assert same_value(table[name], DYNAMICS_TABLE[name].default), name


def test_simulate_sizing_and_workspace_columns_are_documented():
    """Check the CSV columns of simulate, size and workspace, in the code's order."""
    from upspru_dynamics.analysis import sizing, workspace
    from upspru_dynamics.core.simulation import RESULT_COLUMNS
    text = ' '.join(section(INTERFACE, '### CSV columns').split())
    assert ', '.join(RESULT_COLUMNS[:10]) in text
    assert ', '.join(f'{c[:-1]}{{i}}' for c in RESULT_COLUMNS[10:15]) in text
    assert f'{len(RESULT_COLUMNS)} columns' in text
    assert ', '.join(sizing.SIZING_COLUMNS) in text
    assert ', '.join(sizing.MOTOR_COLUMNS) in text
    for name in workspace.COLUMNS:
        assert name in text, name


def test_demo_setpoints_parameters_are_documented():
    """Check each demo_setpoints parameter is named in doc/interface.md."""
    source = (REPO / 'upspru_dynamics' / 'nodes' / 'demo_setpoints.py').read_text()
    names = re.findall(r"Parameter\('([\w.]+)'", source)
    assert 'stamps' in names and 'start_hold' in names, names
    node = section(INTERFACE, '## Node `dynamics_node`')
    for name in names:
        assert f'`{name}`' in node, name
