"""
``design``: multi-objective dimensional synthesis (doc/design.md), NSGA-II on a Dask cluster.

The optimiser is pymoo's NSGA-II, run here in the client by ask and tell:
each generation's designs are split into chunks, evaluated on the cluster
(``cluster.Cluster.run_chunks`` of ``design_eval.evaluate_chunk``: one Dask task
evaluates many designs, each as one batch) and told back in order. The
optimiser's only randomness is its seeded generator, and every evaluation
is a pure function of its design, so a seed gives the same front whatever
the cluster (1, 2, N workers, a separate scheduler), the chunking or the
order in which results come back.

The first population is the ``--config`` robot's values of the variables
(clipped into their ranges) and a seeded Latin hypercube. The Pareto front
is taken over every feasible design evaluated (not only the last
population): no evaluated design dominates a row of ``pareto.csv``. The
``--config`` robot itself is evaluated too (from its YAML as given) and
marked in the figure.

After each generation the whole state (the optimiser, its generator, every
evaluation, the history) is written to ``DIR/checkpoint.pkl`` (a temporary
file renamed onto it: never half-written); ``--resume`` continues from it
and gives the front an uninterrupted run gives. The results appear in DIR
together at the end (``outdir.staged_directory``); a run killed before
leaves only the checkpoint.
"""

from dataclasses import dataclass, field
import hashlib
import importlib.util
import json
import math
from pathlib import Path
import pickle
import shutil
import sys
import time

import numpy as np

from .analyze import infeasible_row_error
from .bags import is_bag, load_setpoints
from .cluster import CHUNKS_PER_THREAD
from .csv_io import CsvError, write_atomic, write_csv_atomic
from .design_eval import CONSTRAINTS, evaluate_chunk, evaluate_config, FLAGS, make_context, \
    Results
from .design_space import load_space, OBJECTIVES
from .motors import load_catalog
from .outdir import staged_directory
from .reach import MIN_INVERSE_CONDITION
from ..core.model import RobotModel
from ..core.parameters import packaged_robot_yaml, parameters_from_dict
from ..core.yaml12 import read_yaml_file

#: Designs per generation at most; fewer for a small budget (``population_size``).
POPULATION = 100
MIN_POPULATION = 8
DEFAULT_BUDGET = 2000
MIN_BUDGET = 10
CHECKPOINT = 'checkpoint.pkl'
CHECKPOINT_VERSION = 1
#: Result files of a finished study, in DIR (``designs/`` beside them).
RESULTS = ('pareto.csv', 'history.csv', 'pareto.png')


class StudyError(ValueError):
    """A study that cannot run or continue, with one line saying why (nothing written)."""


def require_libraries():
    """
    Refuse a study (``StudyError``) when pymoo, dask or distributed is not installed.

    What a study needs beyond the core's libraries (pinned in requirements.txt;
    no rosdep key), each named literally (test_architecture reads the names).
    """
    found = {'pymoo': importlib.util.find_spec('pymoo'),
             'dask': importlib.util.find_spec('dask'),
             'distributed': importlib.util.find_spec('distributed')}
    missing = [name for name, spec in found.items() if spec is None]
    if missing:
        raise StudyError(f'design needs {", ".join(missing)}, not installed here: pip install '
                         '-r requirements.txt (make setup does), or pip install '
                         '"upspru_dynamics[design]"')


@dataclass
class Inputs:
    """
    A study's validated inputs, read before any evaluation.

    ``robot``: the ``--config`` robot's YAML data, ``config``: its path;
    ``space``: the ``DesignSpace``; ``tasks``: ``[(path, t, PlatformState)]``;
    ``motors``: ``motors.Motor``s (empty: no catalog); ``budget``, ``seed``.
    """

    robot: dict
    config: str
    space: object
    tasks: list
    motors: list
    budget: int
    seed: int

    def fingerprint(self):
        """Hash per input (what a checkpoint was made with): name -> hex digest."""
        def digest(*parts):
            h = hashlib.sha256()
            for part in parts:
                h.update(part if isinstance(part, bytes) else
                         json.dumps(part, sort_keys=True, default=repr).encode())
            return h.hexdigest()
        space = self.space
        return {
            'the --config robot': digest(self.robot),
            'the design space (--space)': digest(
                [(v.key, v.low, v.high) for v in space.variables], repr(space.workspace),
                list(space.objectives)),
            'the tasks': digest(*[np.ascontiguousarray(a).tobytes() for _, t, s in self.tasks
                                  for a in (t, s.data)]),
            'the motor catalog (--motors)': digest([repr(m) for m in self.motors]),
            '--budget': digest(self.budget),
            '--seed': digest(self.seed),
        }


def population_size(budget):
    """Designs per generation: ``POPULATION``, or budget / 10 (even, >= ``MIN_POPULATION``)."""
    size = min(POPULATION, max(MIN_POPULATION, budget // 10))
    return size + size % 2


def load_inputs(tasks, space, config=None, motors=None, budget=DEFAULT_BUDGET, seed=0,
                topic=None):
    """
    Read and validate every input of a study (``ValueError`` naming what is wrong).

    ``tasks``: setpoint CSV files or bags (``topic``: a bag's setpoint
    topic), each at least 2 rows; their rows pass the core's input checks
    (planar motion, unit quaternions, finite), named by file and line.
    """
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < MIN_BUDGET:
        raise ValueError(f'--budget must be an integer >= {MIN_BUDGET}, got {budget!r}')
    config_path = str(config) if config else str(packaged_robot_yaml())
    robot = read_yaml_file(config_path, 'robot model file')
    model = RobotModel(parameters_from_dict(robot, source=config_path))
    design_space = load_space(space, robot)
    catalog = load_catalog(motors) if motors else []
    loaded = []
    for path in tasks:
        t, states, lines, unit = load_setpoints(path, topic if is_bag(path) else None)
        if t.shape[0] < 2:
            raise CsvError(path, int(lines[0]), None, 'a task needs at least 2 rows (a '
                           'duration) for the RMS torque and the work', unit=unit)
        try:
            model.checks.rows(states.data)
        except ValueError as exc:
            raise infeasible_row_error(path, exc, 0, lines, unit) from None
        loaded.append((str(path), t, states))
    return Inputs(robot=robot, config=config_path, space=design_space, tasks=loaded,
                  motors=catalog, budget=budget, seed=int(seed))


# --------------------------------------------------------------------------- the optimiser
def _problem(space):
    """Return pymoo's view of the space: bounds, objective and constraint counts, no evaluation."""
    from pymoo.core.problem import Problem
    return Problem(n_var=len(space.variables), n_obj=len(space.objectives),
                   n_ieq_constr=len(CONSTRAINTS), xl=space.low, xu=space.high)


def first_population(inputs, size):
    """
    Return the first population (size, n_var).

    Row 0 is the ``--config`` robot's values (clipped into the ranges), the
    rest pymoo's Latin hypercube (maximin), seeded by ``--seed``.
    """
    from pymoo.operators.sampling.lhs import LHS
    space = inputs.space
    X = LHS().do(_problem(space), size, random_state=np.random.default_rng(inputs.seed))
    X = np.array(X.get('X'), dtype=float)
    X[0] = np.clip(space.values_of(inputs.robot), space.low, space.high)
    return X


def make_algorithm(inputs):
    """Return pymoo's NSGA-II set up for the study (seeded; ended by the budget of evaluations)."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.config import Config
    Config.warnings['not_compiled'] = False
    size = population_size(inputs.budget)
    algorithm = NSGA2(pop_size=size, sampling=first_population(inputs, size))
    algorithm.setup(_problem(inputs.space), termination=('n_evals', inputs.budget),
                    seed=inputs.seed, verbose=False)
    return algorithm


def minimised(space, objectives):
    """Objectives as pymoo minimises them (maximised ones negated); not computed: +inf."""
    F = objectives * space.senses
    return np.where(np.isfinite(F), F, np.inf)


@dataclass
class State:
    """
    Everything a checkpoint holds: the optimiser and what was evaluated.

    ``algorithm``: pymoo's NSGA-II (its generator inside); ``X`` (n, n_var)
    and ``results`` (``design_eval.Results``) of every design evaluated, in
    order; ``generation`` of each; ``history``: one row per generation
    (generation, evaluations, feasible, best per objective); ``config``: the
    ``--config`` robot's ``Results``; ``finished``: the results were written.
    """

    fingerprint: dict
    algorithm: object
    X: np.ndarray
    results: object
    generation: np.ndarray
    history: list = field(default_factory=list)
    config: object = None
    finished: bool = False
    version: int = CHECKPOINT_VERSION


def save_checkpoint(directory, state):
    """Write ``DIR/checkpoint.pkl`` atomically (a temporary file renamed onto it)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    write_atomic(directory / CHECKPOINT,
                 lambda out: pickle.dump(state, out, protocol=pickle.HIGHEST_PROTOCOL))


def remove_leftovers(directory):
    """Remove what a killed run may leave beside its checkpoint: a temporary file, a stage."""
    directory = Path(directory)
    for item in list(directory.glob(f'.{CHECKPOINT}.*.tmp')) + list(directory.glob('.*.staging')):
        if item.is_dir():
            shutil.rmtree(item, ignore_errors=True)
        else:
            item.unlink(missing_ok=True)


def load_checkpoint(directory, inputs):
    """Return the ``State`` in DIR, checked against the inputs (``StudyError``: what differs)."""
    path = Path(directory) / CHECKPOINT
    if not path.is_file():
        raise StudyError(f'{directory}: no {CHECKPOINT} to resume from (start the study '
                         'without --resume)')
    try:
        with open(path, 'rb') as handle:
            state = pickle.load(handle)
    except Exception as exc:                          # noqa: B902 - any unreadable pickle
        raise StudyError(f'{path}: not a readable checkpoint ({type(exc).__name__}: {exc})')
    if getattr(state, 'version', None) != CHECKPOINT_VERSION:
        raise StudyError(f'{path}: a checkpoint of another version of this tool')
    differ = [name for name, value in inputs.fingerprint().items()
              if state.fingerprint.get(name) != value]
    if differ:
        raise StudyError(f'{path}: made with other inputs: {", ".join(differ)} differ; resume '
                         'with the same ones (the number of workers may change)')
    return state


def check_output(directory, resume):
    """Refuse an existing DIR without ``--resume`` (and a file in its place)."""
    path = Path(directory)
    if path.exists() and not path.is_dir():
        raise StudyError(f'{directory}: exists and is not a directory')
    if not resume and path.exists():
        what = 'a stopped study (its checkpoint)' if (path / CHECKPOINT).exists() else \
            'files'
        raise StudyError(f'{directory}: exists and holds {what}: add --resume to continue '
                         'the study in it, or choose another -o')


# --------------------------------------------------------------------------- the run
class Progress:
    """One line per generation on stderr: generation, evaluations/s, ETA (redrawn on a tty)."""

    def __init__(self, budget, stream=None, every=1.0):
        self.budget = budget
        self.stream = sys.stderr if stream is None else stream
        self.every = every
        self.start = time.monotonic()
        self.last = -math.inf
        self.done_here = 0
        isatty = getattr(self.stream, 'isatty', None)
        self.tty = bool(isatty and isatty())

    def update(self, generation, generations, evaluations, new, final=False):
        """Record a generation (``new`` designs evaluated by this run); draw when due."""
        self.done_here += new
        now = time.monotonic()
        if not final and now - self.last < self.every:
            return
        self.last = now
        rate = self.done_here / max(now - self.start, 1e-9)
        left = max(self.budget - evaluations, 0)
        eta = f'ETA {left / rate:.0f} s' if rate > 0 and left else 'done'
        text = (f'design: generation {generation}/{generations}, {evaluations:,}/'
                f'{self.budget:,} evaluations, {rate:.0f} evaluations/s, {eta}')
        self.stream.write(('\r' + text + ('\n' if final else '')) if self.tty else text + '\n')
        self.stream.flush()


def _chunks(X, parts):
    """Split the rows of X into ``parts`` nearly equal consecutive chunks (none empty)."""
    parts = max(1, min(parts, X.shape[0]))
    return [c for c in np.array_split(X, parts) if c.shape[0]]


def no_feasible_message(results, count):
    """Why no design of the first generation is feasible: counts by reason, the closest design."""
    reasons = [f'{int(np.count_nonzero(results.flags & bit))} with {text}'
               for bit, text in FLAGS.items() if np.any(results.flags & bit)]
    c = results.constraints
    closest = c[int(np.argmin(np.maximum(c, 0.0).sum(axis=1)))]
    refused = next((m for m in results.messages if m), None)
    detail = (f'; the closest: joints {max(closest[1], 0.0):.1%} of the stroke beyond their '
              f'limits (less the margin), smallest inverse condition '
              f'{MIN_INVERSE_CONDITION * (1.0 - closest[2]):.3g} ({MIN_INVERSE_CONDITION:g} '
              'needed)' if closest[0] <= 0.0 else '')
    if refused:
        detail += f'; e.g. {refused}'
    return (f'no design of the first generation ({count} evaluated) is feasible: '
            f'{", ".join(reasons)}{detail}. No design in these ranges may reach the required '
            'workspace and tasks: widen the variables or shrink the workspace')


class Study:
    """A design study from its inputs: ``run()`` evaluates it (``write_results`` writes it)."""

    def __init__(self, inputs, output, cluster, stream=None):
        self.inputs = inputs
        self.output = Path(output)
        self.cluster = cluster
        self.stream = stream
        self.context = None

    def evaluate(self, function, X, label):
        """Evaluate X (k, n_var) on the cluster in chunks; ``Results`` in X's order."""
        chunks = _chunks(X, self.cluster.threads() * CHUNKS_PER_THREAD)
        return Results.concatenate(self.cluster.run_chunks(function, self.context, chunks, label))

    def start(self, resume):
        """Return the ``State`` to run from: a new one, or the checkpoint's (``--resume``)."""
        if resume and (self.output / CHECKPOINT).exists():
            return load_checkpoint(self.output, self.inputs)
        if resume:
            load_checkpoint(self.output, self.inputs)          # raises: no checkpoint
        algorithm = make_algorithm(self.inputs)
        n_var, n_obj = len(self.inputs.space.variables), len(self.inputs.space.objectives)
        empty = Results(np.empty((0, n_obj)), np.empty((0, len(CONSTRAINTS))),
                        np.empty(0, dtype=np.int64), np.empty((0, 4), dtype=np.int64), [])
        return State(fingerprint=self.inputs.fingerprint(), algorithm=algorithm,
                     X=np.empty((0, n_var)), results=empty, generation=np.empty(0, dtype=int))

    def run(self, resume=False):
        """Run (or continue) the study to its budget; returns the final ``State``."""
        from pymoo.problems.static import StaticProblem
        state = self.start(resume)
        inputs, space = self.inputs, self.inputs.space
        self.context = self.cluster.context(make_context, inputs.robot, space, inputs.tasks,
                                            inputs.motors)
        if state.config is None:
            state.config = self.evaluate(_config_chunk, np.zeros((1, 1)), 'config')
        algorithm = state.algorithm
        size = population_size(inputs.budget)
        generations = -(-inputs.budget // size)
        progress = Progress(inputs.budget, self.stream)
        while algorithm.has_next():
            pop = algorithm.ask()
            X = pop.get('X')
            generation = len(state.history) + 1
            results = self.evaluate(evaluate_chunk, X, f'design-g{generation}')
            F = minimised(space, results.objectives)
            algorithm.evaluator.eval(StaticProblem(algorithm.problem, F=F,
                                                   G=results.constraints), pop)
            algorithm.tell(infills=pop)
            if generation == 1 and not results.feasible.any():
                raise StudyError(no_feasible_message(results, X.shape[0]))
            state.X = np.concatenate([state.X, X], axis=0)
            state.results = Results.concatenate([state.results, results])
            state.generation = np.concatenate([state.generation,
                                               np.full(X.shape[0], generation)])
            state.history.append(best_so_far(space, state, generation, results))
            save_checkpoint(self.output, state)
            progress.update(generation, max(generations, generation), state.X.shape[0],
                            X.shape[0], final=not algorithm.has_next())
        return state


def _config_chunk(context, X):
    """Evaluate the ``--config`` robot as given (``X`` is a placeholder: one row)."""
    del X
    return evaluate_config(context)


def best_so_far(space, state, generation, new_results):
    """One ``history.csv`` row: generation, evaluations, feasible (this generation), bests."""
    feasible = state.results.feasible
    values = state.results.objectives[feasible] * space.senses
    best = [float(v) for v in (values.min(axis=0) * space.senses)] if values.shape[0] \
        else [math.nan] * len(space.objectives)
    return [generation, int(state.X.shape[0]), int(new_results.feasible.sum())] + best


# --------------------------------------------------------------------------- the front
def pareto_indices(space, state):
    """
    Return the rows of the front among every design evaluated, in ``pareto.csv``'s order.

    Feasible, not dominated by any other feasible evaluated design (pymoo's
    non-dominated sorting), each design once (its first evaluation); sorted
    by the objectives in order (as minimised), then by evaluation.
    """
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting
    feasible = np.flatnonzero(state.results.feasible)
    if feasible.size == 0:
        return feasible
    _, first = np.unique(state.X[feasible], axis=0, return_index=True)
    unique = feasible[np.sort(first)]
    F = state.results.objectives[unique] * space.senses
    front = unique[NonDominatedSorting().do(F, only_non_dominated_front=True)]
    keys = [state.results.objectives[front, k] * space.senses[k]
            for k in range(len(space.objectives))][::-1]
    return front[np.lexsort([front] + keys)]


def _label(name):
    unit = OBJECTIVES[name][0]
    return f'{name} [{unit}]' if unit else name


def _pairs(count):
    """Objective pairs drawn: all of them up to 4 objectives, else the first against each."""
    if count <= 4:
        return [(i, j) for i in range(count) for j in range(i + 1, count)]
    return [(0, j) for j in range(1, count)]


def pareto_figure(path, space, state, front):
    """
    Write pareto.png: feasible evaluated designs (grey), the front (blue), the --config robot.

    One panel per pair of objectives (``_pairs``), in their units.
    """
    from .figures import pyplot
    plt = pyplot()
    pairs = _pairs(len(space.objectives))
    cols = min(3, len(pairs))
    rows = -(-len(pairs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 4.3 * rows + 0.6), dpi=100,
                             squeeze=False)
    feasible = state.results.feasible
    values = state.results.objectives
    config = state.config.objectives[0]
    try:
        for ax, (i, j) in zip(axes.flat, pairs):
            ax.scatter(values[feasible, i], values[feasible, j], s=6, color='0.75',
                       label='feasible designs evaluated')
            ax.scatter(values[front, i], values[front, j], s=18, color='tab:blue',
                       label='Pareto front')
            if np.isfinite(config[[i, j]]).all():
                ax.scatter([config[i]], [config[j]], s=160, marker='*', color='tab:red',
                           edgecolor='black', zorder=5,
                           label='--config robot' + ('' if state.config.feasible[0]
                                                     else ' (infeasible)'))
            ax.set_xlabel(_label(space.objectives[i]))
            ax.set_ylabel(_label(space.objectives[j]))
            ax.ticklabel_format(style='sci', scilimits=(-2, 3), useMathText=True)
            ax.grid(True, alpha=0.3)
        for ax in axes.flat[len(pairs):]:
            ax.set_visible(False)
        axes.flat[0].legend(fontsize=8, loc='best')
        fig.suptitle(f'Pareto front: {front.shape[0]} designs of {state.X.shape[0]:,} '
                     f'evaluated ({int(feasible.sum()):,} feasible); maximised: '
                     + (', '.join(n for n in space.objectives if OBJECTIVES[n][1] < 0)
                        or 'none'))
        fig.tight_layout()
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return path


def _csv(path, header, rows):
    write_csv_atomic(path, header, [rows], formatter=lambda block: ''.join(
        ','.join(row) + '\n' for row in block))


def design_yaml(inputs, x, name):
    """Return the text of a design's complete robot YAML (the --config robot, variables set)."""
    import yaml
    robot = inputs.space.apply(inputs.robot, x)
    header = (f'# {name}: a complete robot YAML written by upspru_dynamics design: the robot '
              f'of {inputs.config}\n# with ' + ', '.join(
                  f'{v.key} = {float(value)!r}' for v, value in zip(inputs.space.variables, x))
              + '\n')
    return header + yaml.safe_dump(robot, sort_keys=False, default_flow_style=None, width=99)


def pareto_rows(inputs, state, front):
    """Rows of pareto.csv (``design``, variables, objectives, motors), values as ``repr``."""
    rows = []
    for n, k in enumerate(front):
        row = [f'designs/{n:03d}.yaml'] + [repr(float(v)) for v in state.X[k]]
        row += [repr(float(v)) for v in state.results.objectives[k]]
        if inputs.motors:
            row += [inputs.motors[m].name if m >= 0 else '' for m in state.results.motors[k]]
        rows.append(row)
    return rows


def write_results(inputs, state, output):
    """Write pareto.csv, designs/NNN.yaml, history.csv and pareto.png into DIR, all or none."""
    space = inputs.space
    front = pareto_indices(space, state)
    output = Path(output)
    for name in RESULTS + ('designs',):             # a resumed run's earlier, same results
        old = output / name
        if old.is_dir():
            for item in old.iterdir():
                item.unlink()
            old.rmdir()
        elif old.exists():
            old.unlink()
    header = ['design'] + list(space.keys) + list(space.objectives)
    header += [f'motor{i}' for i in range(4)] if inputs.motors else []
    with staged_directory(output) as stage:
        (stage / 'designs').mkdir()
        for n, k in enumerate(front):
            (stage / 'designs' / f'{n:03d}.yaml').write_text(
                design_yaml(inputs, state.X[k], f'designs/{n:03d}.yaml'))
        _csv(stage / 'pareto.csv', header, pareto_rows(inputs, state, front))
        _csv(stage / 'history.csv', ['generation', 'evaluations', 'feasible']
             + list(space.objectives),
             [[str(v) if isinstance(v, int) else ('' if math.isnan(v) else repr(v))
               for v in row] for row in state.history])
        pareto_figure(stage / 'pareto.png', space, state, front)
    return front


def run_design(tasks, output, space, config=None, motors=None, budget=DEFAULT_BUDGET, seed=0,
               workers=None, scheduler=None, resume=False, topic=None, stream=None,
               cluster=None):
    """
    Run a design study (see the module docstring); returns a summary dict.

    Everything is read and checked before the cluster starts (``ValueError``
    naming what is wrong). ``cluster``: one to use instead of starting one
    from ``workers`` / ``scheduler`` (left open; ``cluster.Cluster``'s
    methods, e.g. ``cluster.InProcess``). Summary: ``inputs``, ``state``,
    ``front`` (rows of ``state``), ``cluster`` (where it ran),
    ``lost_workers``, ``seconds``, ``evaluated`` (by this run), ``paths``.
    """
    require_libraries()
    from .cluster import Cluster         # distributed, imported when a study runs
    start = time.perf_counter()
    inputs = load_inputs(tasks, space, config, motors, budget, seed, topic)
    check_output(output, resume)
    if resume:
        state = load_checkpoint(output, inputs)
        remove_leftovers(output)
        if state.finished:
            raise StudyError(f'{output}: the study is finished (its results are in it): '
                             'nothing to resume')
    own = cluster is None
    cluster = Cluster(workers=workers, scheduler=scheduler) if own else cluster
    try:
        study = Study(inputs, output, cluster, stream)
        before = state.X.shape[0] if resume else 0
        state = study.run(resume)
        where, lost = cluster.describe(), cluster.lost_workers()
    finally:
        if own:
            cluster.close()
    front = write_results(inputs, state, output)
    state.finished = True
    save_checkpoint(output, state)
    names = ['pareto.csv', 'designs/', 'history.csv', 'pareto.png', CHECKPOINT]
    return {'inputs': inputs, 'state': state, 'front': front, 'cluster': where,
            'lost_workers': lost, 'seconds': time.perf_counter() - start,
            'evaluated': state.X.shape[0] - before,
            'paths': [Path(output) / name for name in names]}


def _change(before, after, sense):
    """Percent change (signed) and whether it improves."""
    if not (np.isfinite(before) and before != 0.0):
        return math.nan
    return 100.0 * (after - before) / abs(before)


def dominating(space, state, front):
    """Return the front's rows that dominate or equal the --config robot (all objectives)."""
    config = state.config.objectives[0] * space.senses
    if not np.isfinite(config).all():
        return front[:0]
    values = state.results.objectives[front] * space.senses
    return front[np.all(values <= config, axis=1)]


def format_report(summary):
    """Text for stdout: the run, the --config robot, the front and the improvements."""
    inputs, state, front = summary['inputs'], summary['state'], summary['front']
    space = inputs.space
    seconds = summary['seconds']
    rate = summary['evaluated'] / seconds if seconds > 0 else math.nan
    out = [f'design: {state.X.shape[0]:,} designs evaluated ({summary["evaluated"]:,} by this '
           f'run, {rate:.0f} evaluations/s end to end) on {summary["cluster"]}; '
           f'{int(state.results.feasible.sum()):,} feasible; {len(state.history)} generations']
    if summary['lost_workers']:
        out.append(f'workers lost during the run: {summary["lost_workers"]} (Dask reran their '
                   'tasks on the other workers: the results are the same, only the time '
                   'differs)')
    config = state.config
    verdict = 'feasible' if config.feasible[0] else 'infeasible (' + '; '.join(
        text for bit, text in FLAGS.items() if config.flags[0] & bit) + ')'
    out.append(f'--config robot ({inputs.config}): {verdict}')
    better = dominating(space, state, front)
    out.append(f'Pareto front: {front.shape[0]} designs (pareto.csv); {better.shape[0]} of '
               'them dominate or equal the --config robot')
    width = max(len(n) for n in space.objectives)
    for k, name in enumerate(space.objectives):
        unit = OBJECTIVES[name][0]
        before = config.objectives[0, k]
        line = f'  {name:<{width}}  --config {before:.5g} {unit}'.rstrip()
        pool = better if better.shape[0] else front
        if pool.shape[0]:
            values = state.results.objectives[pool, k] * space.senses[k]
            pick = pool[int(np.argmin(values))]
            value = state.results.objectives[pick, k]
            row = int(np.flatnonzero(front == pick)[0])
            change = _change(before, value, space.senses[k])
            text = 'n/a' if math.isnan(change) else f'{change:+.1f} %'
            line += (f'  ->  {value:.5g} {unit}'.rstrip()
                     + f' ({text}, designs/{row:03d}.yaml'
                     + (')' if better.shape[0] else '; it does not dominate the --config '
                        'robot)'))
        out.append(line)
    return '\n'.join(out)
