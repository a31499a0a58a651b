"""
Design studies for the tests and the benchmark: tasks, a space, and an independent re-evaluation.

``write_tasks(directory, rate)`` writes the two tasks the studies use (the
reference example and a second rest-to-rest motion, setpoint CSVs at
``rate`` Hz); ``write_space(path, ...)`` a SPACE.yaml (``SPACE`` with
changes); ``reevaluate(design_yaml, tasks, space, motors)`` a design's
objectives as ``size``, ``analyze`` and ``workspace`` give them for its
YAML (not through ``design_eval``), with whether every task row and
workspace pose is reachable; ``read_csv(path)`` (header, rows).
"""

import copy
import csv
import math
from pathlib import Path

import numpy as np
from upspru_dynamics import RobotModel
from upspru_dynamics.analysis import sizing, workspace
from upspru_dynamics.analysis.bags import load_setpoints
from upspru_dynamics.analysis.csv_io import write_setpoints
from upspru_dynamics.analysis.design_space import load_space
from upspru_dynamics.analysis.motors import load_catalog
from upspru_dynamics.core.trajectory import euler_to_quaternion, PointToPoint, \
    reference_example
from upspru_dynamics.core.yaml12 import read_yaml_file
from upspru_dynamics.logic.watchdog import WatchdogConfig
import yaml

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
ROBOT = CONFIG / 'robot.yaml'
MOTORS = CONFIG / 'motors.example.yaml'
#: The second task: (z [m], roll, pitch, yaw [deg]) from, to, in 4 s.
SECOND = ((0.45, 6.0, 4.0, 16.0), (0.49, -6.0, -4.0, 11.0))
#: A small space: three variables, 81 workspace poses, every objective.
SPACE = {
    'variables': [{'key': 'base_radius', 'low': 0.15, 'high': 0.26},
                  {'key': 'platform_radius', 'low': 0.12, 'high': 0.21},
                  {'key': 'actuator.screw_lead', 'low': 0.004, 'high': 0.02}],
    'workspace': {'z': [0.40, 0.52], 'roll': [-8.0, 8.0], 'pitch': [-8.0, 8.0],
                  'yaw': [8.0, 20.0], 'steps': 3},
    'objectives': ['peak_torque_central', 'peak_torque_outer', 'rms_torque_central',
                   'rms_torque_outer', 'peak_speed', 'energy', 'moving_mass',
                   'worst_inverse_condition'],
}


def second_motion():
    """Return the second task's motion (``SECOND``, 4 s), like ``trajectory`` makes it."""
    start, end = ([v[0]] + [math.radians(a) for a in v[1:]] for v in SECOND)
    return PointToPoint(start, end, 4.0)


def write_tasks(directory, rate=1000.0, rows=None):
    """
    Write ref.csv (the reference example) and second.csv (``SECOND``) in ``directory``.

    ``rate`` [Hz] over 4 s, or ``rows`` rows each; returns the two paths.
    """
    directory = Path(directory)
    count = rows if rows is not None else int(round(4.0 * rate)) + 1
    t = np.linspace(0.0, 4.0, count)
    paths = []
    for name, motion in (('ref.csv', reference_example()), ('second.csv', second_motion())):
        paths.append(write_setpoints(directory / name, t, motion(t)))
    return paths


def write_space(path, **changes):
    """Write a SPACE.yaml: ``SPACE`` with its top-level keys replaced by ``changes``."""
    data = copy.deepcopy(SPACE)
    data.update(changes)
    Path(path).write_text(yaml.safe_dump(data, sort_keys=False))
    return Path(path)


def read_csv(path):
    """Return (header, rows) of a CSV file, cells as text."""
    with open(path, newline='') as handle:
        rows = list(csv.reader(handle))
    return rows[0], rows[1:]


def reevaluate(design_yaml, tasks, space_path, motors=None):
    """
    Return a design's numbers from its YAML as the tools give them: (objectives, reach, motors).

    The sizing of ``size`` (``sizing.read_motion``, ``motion_needs``,
    ``combine``, ``motor_margins``, ``recommend``), the inverse condition of
    ``workspace`` (``workspace.evaluate_poses``) over the space's grid, the
    moving mass from the parameters. ``reach``: every task row and workspace
    pose inside the limits by the watchdog's margin with inverse condition
    >= twice its error threshold (from ``solve_batch``, as ``analyze``).
    """
    model = RobotModel.from_yaml(design_yaml)
    space = load_space(space_path, read_yaml_file(design_yaml, 'robot'))
    motions = [sizing.read_motion(model, path) for path in tasks]
    needs = sizing.combine([sizing.motion_needs(m) for m in motions])
    z, roll, pitch, yaw = space.workspace.poses()
    watchdog = WatchdogConfig()
    icond, _, _ = workspace.evaluate_poses(model, z, roll, pitch, yaw,
                                           watchdog.error_threshold)
    p = model.robot_parameters                 # the moving mass: without a payload
    values = {
        'peak_torque_central': needs.peak_torque[0],
        'peak_torque_outer': needs.peak_torque[1:].max(),
        'rms_torque_central': needs.rms_torque[0],
        'rms_torque_outer': needs.rms_torque[1:].max(),
        'peak_speed': needs.peak_speed.max(),
        'energy': needs.required_work.sum(),
        'moving_mass': p.platform_mass + 4 * p.platform_strut_mass + 3 * p.base_strut_mass,
        'worst_inverse_condition': icond.min(),
    }
    lo = model.joint_limits[:, 0] + watchdog.joint_margin
    hi = model.joint_limits[:, 1] - watchdog.joint_margin
    minimum = 2.0 * watchdog.error_threshold
    reach = True
    for motion, path in zip(motions, tasks):
        sol = model.solve_batch(load_setpoints(path)[1], parts=False)
        reach &= bool(np.all((sol.q >= lo) & (sol.q <= hi))
                      and sol.inverse_condition.min() >= minimum)
    q, _, ws_icond = model.inverse_kinematics(*_poses(z, roll, pitch, yaw))
    reach &= bool(np.all((q >= lo) & (q <= hi)) and ws_icond.min() >= minimum)
    chosen = []
    if motors:
        catalog = load_catalog(motors)
        margins = [sizing.motor_margins(motions, m, p.rotor_inertia) for m in catalog]
        chosen = [None if c is None else catalog[c].name
                  for c, _ in sizing.recommend(catalog, margins)]
    return {k: float(v) for k, v in values.items()}, reach, chosen


def _poses(z, roll, pitch, yaw):
    position = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    return position, euler_to_quaternion(np.radians(roll), np.radians(pitch), np.radians(yaw))
