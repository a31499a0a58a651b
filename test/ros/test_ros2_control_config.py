"""
The example ros2_control configurations (config/ros2_control/) and doc/ros.md's remaps.

They cannot run here (ros2_control is not on PyPI): this checks that they
parse as --params-file YAML, name the controller types and our joints
(dynamics_node's ``joint_names``), use parameter names joint_trajectory_controller
(Jazzy) declares, and that doc/ros.md's remaps connect our topics to the
controllers' topics. No DDS.
"""

from pathlib import Path
import re
import shlex

import pytest
from upspru_dynamics.logic.dynamics_node_parameters import DEFAULTS
import yaml

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'ros2_control'
JTC_FILE = CONFIG / 'upspru_joint_trajectory_controller.yaml'
EFFORT_FILE = CONFIG / 'upspru_effort_controller.yaml'
JOINTS = DEFAULTS['joint_names']
#: Top-level parameters of joint_trajectory_controller on Jazzy (its parameter definition).
JTC_PARAMETERS = {
    'joints', 'command_joints', 'command_interfaces', 'state_interfaces', 'speed_scaling',
    'allow_partial_joints_goal', 'open_loop_control', 'interpolate_from_desired_state',
    'allow_integration_in_goal_trajectories',
    'set_last_command_interface_value_as_state_on_activation', 'action_monitor_rate',
    'interpolation_method', 'allow_nonzero_velocity_at_trajectory_end', 'cmd_timeout', 'gains',
    'constraints'}


def load(path):
    data = yaml.safe_load(path.read_text())
    assert isinstance(data, dict)
    for node, body in data.items():
        assert set(body) == {'ros__parameters'}, f'{path.name}: {node} is not a params block'
    return {node: body['ros__parameters'] for node, body in data.items()}


def controllers(params):
    manager = params['controller_manager']
    assert manager['update_rate'] > 0
    return {name: value['type'] for name, value in manager.items()
            if isinstance(value, dict) and 'type' in value}


def test_joint_trajectory_controller_file():
    params = load(JTC_FILE)
    assert controllers(params) == {
        'joint_state_broadcaster': 'joint_state_broadcaster/JointStateBroadcaster',
        'upspru_trajectory_controller': 'joint_trajectory_controller/JointTrajectoryController'}
    jtc = params['upspru_trajectory_controller']
    assert set(jtc) <= JTC_PARAMETERS, set(jtc) - JTC_PARAMETERS
    assert jtc['joints'] == JOINTS
    assert jtc['command_interfaces'] == ['position', 'effort']
    assert jtc['state_interfaces'] == ['position', 'velocity']
    tolerances = jtc['constraints']
    assert set(JOINTS) <= set(tolerances)
    for joint in JOINTS:
        assert set(tolerances[joint]) <= {'trajectory', 'goal'}


def test_effort_controller_file():
    params = load(EFFORT_FILE)
    assert controllers(params) == {
        'joint_state_broadcaster': 'joint_state_broadcaster/JointStateBroadcaster',
        'upspru_effort_controller': 'effort_controllers/JointGroupEffortController'}
    assert params['upspru_effort_controller'] == {'joints': JOINTS}


def test_node_params_file_names_the_same_joints():
    node = yaml.safe_load((REPO / 'config' / 'dynamics_node.yaml').read_text())
    assert node['/**']['ros__parameters']['joint_names'] == JOINTS


def readme_commands():
    """Return doc/ros.md's ros2_control section as its shell commands (lines joined)."""
    text = (REPO / 'doc' / 'ros.md').read_text()
    section = text.split('## Integrating with ros2_control', 1)[1].split('\n## ', 1)[0]
    blocks = re.findall(r'```bash\n(.*?)```', section, re.S)
    assert len(blocks) == 2
    return [shlex.split(block.replace('\\\n', ' '), comments=True) for block in blocks]


def remaps(argv):
    return dict(argv[i + 1].split(':=', 1) for i, a in enumerate(argv[:-1]) if a == '-r')


def split_commands(words):
    commands, current = [], []
    for word in words:
        if word == 'ros2' and current:
            commands.append(current)
            current = []
        current.append(word)
    return commands + [current]


@pytest.mark.parametrize('block, config, controller, ours, theirs', [
    (0, JTC_FILE, 'upspru_trajectory_controller', 'trajectory/actuators', 'joint_trajectory'),
    (1, EFFORT_FILE, 'upspru_effort_controller', 'actuator/effort_command', 'commands'),
])
def test_readme_remaps_connect_our_topics(block, config, controller, ours, theirs):
    manager, node = split_commands(readme_commands()[block])
    assert manager[:4] == ['ros2', 'run', 'controller_manager', 'ros2_control_node']
    assert manager[manager.index('--params-file') + 1] == str(config.relative_to(REPO))
    assert node[:4] == ['ros2', 'run', 'upspru_dynamics', 'dynamics_node']
    mapped = remaps(node)
    assert mapped[ours] == f'/{controller}/{theirs}'       # the controller's ~/<topic>
    assert mapped['joint_states'] == '/joint_states'         # joint_state_broadcaster's
    assert mapped['__ns'] == '/upspru'
    if ours == 'actuator/effort_command':
        assert 'publish_effort_command:=true' in node


def test_installed_with_the_package():
    from devkit import harness
    share = harness.install_prefix() / 'share' / 'upspru_dynamics' / 'config' / 'ros2_control'
    for path in (JTC_FILE, EFFORT_FILE):
        assert (share / path.name).read_text() == path.read_text()
