"""
One design's numbers for ``design`` (doc/design.md): its reach, its sizing, its objectives.

A ``Context`` holds what every evaluation of a study shares: the
``--config`` robot's YAML data and the design space, every row of every
task stacked in one ``PlatformState`` batch, the workspace's poses, the
motor catalog. It is built once and sent once to each Dask worker;
``evaluate_chunk`` then evaluates many designs per Dask task. One design:

1. its robot YAML (the variables applied) and its ``RobotModel``; a robot
   the core refuses is infeasible (``INVALID``);
2. the workspace's poses through one ``inverse_kinematics`` batch;
3. when they are all reachable, every task row through one
   ``solve_batch`` (totals only, no jerk; its q and inverse condition give the
   rows' reach), then ``sizing.motion_needs`` per task, ``sizing.combine``
   and, with motors, ``sizing.motor_margins`` and ``sizing.recommend``,
   exactly as ``size`` does; otherwise the rows' kinematics alone.

The results do not depend on which worker ran a design or on the other
designs of its chunk: each design is its own batch (each worker thread's
result buffer is reused, ``solve_batch(out=...)``), in one thread.

Constraints (pymoo's convention, <= 0 feasible), per design: ``invalid``
(1000 for a robot the core refuses), ``joints`` (the worst joint excess
beyond its limits shrunk by the watchdog's margin, over the workspace and
every task row, relative to the mean stroke), ``singularity`` ((0.008 -
the smallest inverse condition) / 0.008), ``motors`` (with a catalog: the
largest, over the actuators, of minus the best motor's worst margin).
"""

from dataclasses import dataclass
import math
import threading

import numpy as np

from . import reach
from .design_space import OBJECTIVES
from .sizing import combine, MARGINS, Motion, motion_needs, motor_margins, recommend
from ..core.model import RobotModel
from ..core.parameters import parameters_from_dict
from ..core.state import PlatformState
from ..core.trajectory import euler_to_quaternion

CONSTRAINTS = ('invalid', 'joints', 'singularity', 'motors')
INVALID = 1000.0
#: Why a design is infeasible: bits of ``Results.flags``.
FLAGS = {1: 'a robot the core refuses', 2: "a joint limit on the workspace's poses",
         4: 'a near-singular workspace pose', 8: "a joint limit on a task's rows",
         16: 'a near-singular task row', 32: 'no motor of the catalog fits an actuator'}
#: Objectives that need the dynamics (the others are kinematics and masses).
DYNAMIC = ('peak_torque_central', 'peak_torque_outer', 'rms_torque_central',
           'rms_torque_outer', 'peak_speed', 'energy')
#: Per thread (a Dask worker may run several tasks at once): rows -> the Solution of its
#: last batch, refilled by the next.
_buffers = threading.local()


@dataclass
class Context:
    """
    What every evaluation of a study shares (sent once to each worker).

    ``robot``: the ``--config`` robot YAML data; ``space``: the
    ``DesignSpace``; ``names``: the tasks' names; ``times``: their t (n_k,)
    [s]; ``states``: all their rows, stacked (N, 31); ``bounds``: each
    task's (start, stop) in it; ``workspace``: (position (W, 3), orientation
    (W, 4)) of the required poses, or None; ``motors``: ``motors.Motor``s.
    """

    robot: dict
    space: object
    names: tuple
    times: tuple
    states: np.ndarray
    bounds: tuple
    workspace: object
    motors: tuple

    @property
    def dynamics(self):
        """Whether an evaluation solves the task rows: a dynamic objective, or motors."""
        return bool(self.motors) or any(name in DYNAMIC for name in self.space.objectives)


def make_context(robot, space, tasks, motors=()):
    """
    Build the ``Context`` from the tasks, ``[(name, t (n,), PlatformState)]``.

    The workspace's poses are the space's grid (``Workspace.poses``), as
    quaternions of R = Rz(yaw) Ry(pitch) Rx(roll).
    """
    names = tuple(name for name, _, _ in tasks)
    stops = np.cumsum([t.shape[0] for _, t, _ in tasks])
    bounds = tuple((int(b - t.shape[0]), int(b)) for b, (_, t, _) in zip(stops, tasks))
    # column-major: solve_batch reads the state by columns (no copy per design)
    states = np.asfortranarray(np.concatenate([s.data for _, _, s in tasks], axis=0))
    workspace = None
    if space.workspace is not None:
        z, roll, pitch, yaw = space.workspace.poses()
        position = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
        workspace = (position, euler_to_quaternion(np.radians(roll), np.radians(pitch),
                                                   np.radians(yaw)))
    return Context(robot=robot, space=space, names=names,
                   times=tuple(t for _, t, _ in tasks), states=states, bounds=bounds,
                   workspace=workspace, motors=tuple(motors))


@dataclass
class Results:
    """
    Evaluations of k designs, arrays with a leading k.

    ``objectives`` (k, n_obj) in the objectives' units (``OBJECTIVES``;
    NaN where not computed: the dynamics of a design that misses the
    workspace), ``constraints`` (k, 4) (``CONSTRAINTS``, <= 0 feasible),
    ``flags`` (k,) (``FLAGS`` bits), ``motors`` (k, 4) (the recommended
    motor's index in the catalog per actuator, -1: none or no catalog),
    ``messages``: why the core refused a robot (or None), per design.
    """

    objectives: np.ndarray
    constraints: np.ndarray
    flags: np.ndarray
    motors: np.ndarray
    messages: list

    @property
    def feasible(self):
        """Return a bool per design (k,): every constraint <= 0."""
        return np.all(self.constraints <= 0.0, axis=1)

    @classmethod
    def concatenate(cls, parts):
        """Join the results of several chunks, in order."""
        return cls(*(np.concatenate([getattr(p, name) for p in parts], axis=0)
                     for name in ('objectives', 'constraints', 'flags', 'motors')),
                   messages=[m for p in parts for m in p.messages])


def _solve(model, states):
    """Solve the stacked task rows (totals only, one thread), into this thread's buffer."""
    rows = states.data.shape[0]
    mine = _buffers.__dict__.setdefault('solutions', {})
    solution = model.solve_batch(states, parts=False, workers=1, out=mine.get(rows), jerk=False)
    mine[rows] = solution
    return solution


def moving_mass(parameters):
    """Return the moving mass [kg]: platform, 4 platform struts, 3 base struts (not b0's)."""
    return (parameters.platform_mass + 4.0 * parameters.platform_strut_mass
            + 3.0 * parameters.base_strut_mass)


def objective_values(needs, parameters, workspace_icond):
    """Every objective of ``OBJECTIVES`` by name, from ``sizing.Needs`` (or None) and the rest."""
    out = dict.fromkeys(OBJECTIVES, math.nan)
    if needs is not None:
        out.update(peak_torque_central=float(needs.peak_torque[0]),
                   peak_torque_outer=float(needs.peak_torque[1:].max()),
                   rms_torque_central=float(needs.rms_torque[0]),
                   rms_torque_outer=float(needs.rms_torque[1:].max()),
                   peak_speed=float(needs.peak_speed.max()),
                   energy=float(needs.required_work.sum()))
    out['moving_mass'] = float(moving_mass(parameters))
    if workspace_icond is not None:
        out['worst_inverse_condition'] = float(workspace_icond.min())
    return out


def motions_of(context, model, solution):
    """``sizing.Motion`` per task: views into the stacked solution (rotor acceleration G qdd)."""
    tau, speed, qdd = solution.tau, solution.motor_speed, solution.qdd
    return [Motion(path=name, t=t, tau=tau[a:b], speed=speed[a:b],
                   rotor_acceleration=model.transmission * qdd[a:b], warnings=[])
            for name, t, (a, b) in zip(context.names, context.times, context.bounds)]


def evaluate_robot(context, robot):
    """
    Evaluate one robot YAML (nested data): (objectives by name, constraints (4,), flags, motors).

    See the module docstring; ``motors`` (4,): the recommended motor's index
    per actuator (-1: none fits, or no catalog). A robot the core refuses
    raises nothing: its ``invalid`` constraint says so (and ``flags`` 1).
    """
    try:
        parameters = parameters_from_dict(robot, source='design')
    except ValueError as exc:
        values = dict.fromkeys(OBJECTIVES, math.nan)
        return values, np.array([INVALID, 0.0, 0.0, 0.0]), 1, np.full(4, -1), str(exc)
    model = RobotModel(parameters)
    limits = model.joint_limits
    stroke = float(np.mean(limits[:, 1] - limits[:, 0]))
    flags, excess, icond_min, ws_icond = 0, -math.inf, math.inf, None
    if context.workspace is not None:
        q, _, ws_icond = model.inverse_kinematics(*context.workspace)
        excess = float(reach.joint_excess(q, limits).max())
        icond_min = float(ws_icond.min())
        flags |= (2 if excess > 0.0 else 0) | (4 if icond_min < reach.MIN_INVERSE_CONDITION
                                               else 0)
    states = PlatformState.from_array(context.states)
    solution = None
    if flags == 0 and context.dynamics:
        try:
            solution = _solve(model, states)
        except ValueError:            # a singular row: infeasible, its kinematics say how far
            solution = None
    if solution is not None:
        q, icond = solution.q, solution.inverse_condition
    else:
        q, _, icond = model.inverse_kinematics(states.position, states.orientation)
    task_excess, task_icond = float(reach.joint_excess(q, limits).max()), float(icond.min())
    flags |= (8 if task_excess > 0.0 else 0) | (16 if task_icond < reach.MIN_INVERSE_CONDITION
                                                else 0)
    excess, icond_min = max(excess, task_excess), min(icond_min, task_icond)
    needs, chosen, motor_violation = None, np.full(4, -1), 0.0
    if solution is not None:
        motions = motions_of(context, model, solution)
        needs = combine([motion_needs(m) for m in motions])
        if context.motors:
            margins = [motor_margins(motions, motor, parameters.rotor_inertia)
                       for motor in context.motors]
            chosen = np.array([-1 if c is None else c
                               for c, _ in recommend(context.motors, margins)])
            best = np.max([np.min([m[x] for x in MARGINS], axis=0) for m in margins], axis=0)
            motor_violation = float(-best.min())
            flags |= 32 if np.any(chosen < 0) else 0
    if context.motors and solution is None:
        motor_violation = 0.0                     # not computed: the kinematics fail first
    constraints = np.array([0.0, excess / stroke,
                            (reach.MIN_INVERSE_CONDITION - icond_min)
                            / reach.MIN_INVERSE_CONDITION, motor_violation])
    return objective_values(needs, parameters, ws_icond), constraints, flags, chosen, None


def evaluate_chunk(context, X):
    """Evaluate the designs X (k, n_var) of ``context.space``: ``Results``, in X's order."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    k = X.shape[0]
    names = context.space.objectives
    objectives = np.empty((k, len(names)))
    constraints = np.empty((k, len(CONSTRAINTS)))
    flags = np.zeros(k, dtype=np.int64)
    motors = np.full((k, 4), -1, dtype=np.int64)
    messages = []
    for i, x in enumerate(X):
        values, constraints[i], flags[i], motors[i], message = evaluate_robot(
            context, context.space.apply(context.robot, x))
        objectives[i] = [values[name] for name in names]
        messages.append(message)
    return Results(objectives, constraints, flags, motors, messages)


def evaluate_config(context):
    """Evaluate the ``--config`` robot itself (its YAML data as given): a ``Results`` of one."""
    values, constraints, flags, motors, message = evaluate_robot(context, context.robot)
    return Results(np.array([[values[name] for name in context.space.objectives]]),
                   constraints[None], np.array([flags]), motors[None], [message])
