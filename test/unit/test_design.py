"""``design``: the evaluation against the tools, the front, the checkpoint, bad inputs."""

import contextlib
import io
import math
from pathlib import Path
import pickle

from devkit.design_study import MOTORS, read_csv, reevaluate, ROBOT, SPACE, write_space, \
    write_tasks
import numpy as np
import pytest
from upspru_dynamics.analysis import design
from upspru_dynamics.analysis.cli import main
from upspru_dynamics.analysis.cluster import InProcess
from upspru_dynamics.analysis.design_eval import CONSTRAINTS
from upspru_dynamics.analysis.design_space import load_space, OBJECTIVES, space_from_dict
from upspru_dynamics.core.yaml12 import read_yaml_file

BUDGET = 40


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Two tasks at 50 Hz (201 rows each) and the small space."""
    root = tmp_path_factory.mktemp('design')
    return {'tasks': [str(p) for p in write_tasks(root, rate=50.0)],
            'space': str(write_space(root / 'space.yaml')), 'root': root}


def run(files, output, cluster=None, **options):
    """Run a study in this process (``InProcess``); returns the summary."""
    settings = {'motors': str(MOTORS), 'budget': BUDGET, 'seed': 3}
    settings.update(options)
    return design.run_design(files['tasks'], output, files['space'],
                             cluster=cluster or InProcess(), stream=io.StringIO(),
                             **settings)


@pytest.fixture(scope='module')
def study(files):
    """One finished study in ``root/study``."""
    summary = run(files, files['root'] / 'study')
    return summary, files['root'] / 'study'


def test_every_pareto_number_is_what_size_and_workspace_give(study, files):
    """Re-evaluate each Pareto row from its designs/NNN.yaml: <= 1e-9 relative."""
    _, out = study
    header, rows = read_csv(out / 'pareto.csv')
    objectives = SPACE['objectives']
    assert header == (['design'] + [v['key'] for v in SPACE['variables']] + objectives
                      + [f'motor{i}' for i in range(4)])
    assert rows
    for row in rows:
        cells = dict(zip(header, row))
        values, reach, motors = reevaluate(out / cells['design'], files['tasks'],
                                           files['space'], MOTORS)
        assert reach, cells['design']
        for name in objectives:
            assert float(cells[name]) == pytest.approx(values[name], rel=1e-9, abs=0), name
        assert [cells[f'motor{i}'] for i in range(4)] == motors


def test_size_itself_agrees_on_a_pareto_design(study, files, tmp_path):
    """``size --config designs/000.yaml --motors``: the same peaks, RMS, work and motors."""
    _, out = study
    header, rows = read_csv(out / 'pareto.csv')
    cells = dict(zip(header, rows[0]))
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(['size', *files['tasks'], '-o', str(tmp_path / 'size'), '--config',
                     str(out / cells['design']), '--motors', str(MOTORS)]) == 0
    _, sizing = read_csv(tmp_path / 'size' / 'sizing.csv')
    peak = [float(r[1]) for r in sizing]
    rms = [float(r[2]) for r in sizing]
    assert float(cells['peak_torque_central']) == pytest.approx(peak[0], rel=1e-9)
    assert float(cells['rms_torque_outer']) == pytest.approx(max(rms[1:]), rel=1e-9)
    assert float(cells['energy']) == pytest.approx(sum(float(r[5]) for r in sizing), rel=1e-9)
    assert float(cells['peak_speed']) == pytest.approx(max(float(r[3]) for r in sizing),
                                                       rel=1e-9)


def test_the_design_yaml_is_the_config_robot_with_the_variables(study):
    """Each designs/NNN.yaml is complete: the --config robot's keys, the variables set."""
    _, out = study
    header, rows = read_csv(out / 'pareto.csv')
    robot = read_yaml_file(ROBOT, 'robot')
    space = load_space(out.parent / 'space.yaml', robot)
    for row in rows:
        cells = dict(zip(header, row))
        data = read_yaml_file(out / cells['design'], 'design')
        x = [float(cells[v.key]) for v in space.variables]
        assert data == space.apply(robot, x)
        assert np.allclose(space.values_of(data), x, rtol=1e-12)


def test_pareto_rows_are_feasible_and_none_is_dominated(study):
    """Against every design evaluated (the checkpoint's), in the objectives' senses."""
    summary, out = study
    with open(out / design.CHECKPOINT, 'rb') as handle:
        state = pickle.load(handle)
    space = summary['inputs'].space
    header, rows = read_csv(out / 'pareto.csv')
    front = np.array([[float(dict(zip(header, r))[n]) for n in space.objectives]
                      for r in rows]) * space.senses
    feasible = state.results.feasible
    assert feasible.sum() >= len(rows)
    every = state.results.objectives[feasible] * space.senses
    for f in front:
        dominated = np.all(every <= f, axis=1) & np.any(every < f, axis=1)
        assert not dominated.any()
    assert state.X.shape[0] >= BUDGET
    assert np.all(np.isfinite(state.results.objectives[feasible]))


def test_the_config_robot_is_evaluated_and_dominated_or_equalled(study, files):
    """The --config robot is evaluated as given, and the front holds a design at least as good."""
    summary, out = study
    state, space = summary['state'], summary['inputs'].space
    values, reach, _ = reevaluate(ROBOT, files['tasks'], files['space'])
    config = state.config.objectives[0]
    for k, name in enumerate(space.objectives):
        assert config[k] == pytest.approx(values[name], rel=1e-9), name
    assert bool(state.config.feasible[0]) == reach
    assert design.dominating(space, state, summary['front']).size >= 1
    report = design.format_report(summary)
    assert '--config robot' in report and 'dominate or equal' in report
    for name in space.objectives:
        assert name in report


def test_history_has_a_row_per_generation(study):
    """history.csv: generation, evaluations, feasible, the best so far per objective."""
    summary, out = study
    header, rows = read_csv(out / 'history.csv')
    assert header == ['generation', 'evaluations', 'feasible'] + SPACE['objectives']
    assert [int(r[0]) for r in rows] == list(range(1, len(rows) + 1))
    assert int(rows[-1][1]) == summary['state'].X.shape[0]
    best = np.array([[float(c) for c in r[3:]] for r in rows]) * summary['inputs'].space.senses
    assert np.all(np.diff(best, axis=0) <= 0.0)          # the best so far never worsens
    assert (out / 'pareto.png').stat().st_size > 10000


class Stopping(InProcess):
    """An in-process cluster that stops the run (KeyboardInterrupt) at a chunk."""

    def __init__(self, after):
        self.after = after
        self.calls = 0

    def run_chunks(self, function, context, chunks, label='design'):
        """Run chunks until ``after`` of them ran, then stop."""
        self.calls += 1
        if self.calls > self.after:
            raise KeyboardInterrupt
        return super().run_chunks(function, context, chunks, label)


def test_resume_after_a_stop_gives_the_same_front(study, files):
    """Stopped in generation 3 (the checkpoint after 2), resumed: the same files."""
    _, out = study
    stopped = files['root'] / 'stopped'
    with pytest.raises(KeyboardInterrupt):
        run(files, stopped, cluster=Stopping(after=3))      # config, generations 1 and 2
    assert sorted(p.name for p in stopped.iterdir()) == [design.CHECKPOINT]
    with pytest.raises(design.StudyError, match='--resume'):
        run(files, stopped)
    summary = run(files, stopped, resume=True)
    assert summary['evaluated'] < summary['state'].X.shape[0]
    for name in ('pareto.csv', 'history.csv'):
        assert (stopped / name).read_text() == (out / name).read_text(), name
    assert sorted(p.read_text() for p in (stopped / 'designs').iterdir()) == \
        sorted(p.read_text() for p in (out / 'designs').iterdir())
    with pytest.raises(design.StudyError, match='finished'):
        run(files, stopped, resume=True)


class Chunky(InProcess):
    """An in-process cluster that claims three threads (other chunks, reversed back)."""

    def threads(self):
        """Return 3."""
        return 3

    def run_chunks(self, function, context, chunks, label='design'):
        """Evaluate the chunks last first, return them in order."""
        return [function(context, c) for c in chunks[::-1]][::-1]


def test_the_front_does_not_depend_on_the_chunks(study, files):
    """Other chunks, evaluated in another order: the same pareto.csv."""
    _, out = study
    run(files, files['root'] / 'chunky', cluster=Chunky())
    assert (files['root'] / 'chunky' / 'pareto.csv').read_text() == \
        (out / 'pareto.csv').read_text()


def test_resume_refuses_other_inputs(study, files):
    """A checkpoint made with another seed or budget: refused, naming it."""
    _, out = study
    with pytest.raises(design.StudyError, match='--seed'):
        run(files, out, resume=True, seed=4)
    with pytest.raises(design.StudyError, match='--budget'):
        run(files, out, resume=True, budget=BUDGET + 10)


def cli_error(argv, capsys):
    """Run the CLI, expecting exit 1; returns its error line."""
    assert main(argv) == 1
    return capsys.readouterr().err


def design_argv(files, output, space=None, *extra):
    """Return the argv of a study of the two tasks."""
    return ['design', *files['tasks'], '-o', str(output), '--space',
            str(space or files['space']), '--budget', '10', '--workers', '1', *extra]


@pytest.mark.parametrize('change, message', [
    ({'variables': [{'key': 'actuator.screw_pitch', 'low': 0.004, 'high': 0.02}]},
     'variables[0] (actuator.screw_pitch): unknown key'),
    ({'variables': [{'key': 'base_radius', 'low': 0.2, 'high': 0.2}]},
     'low 0.2 must be below high 0.2'),
    ({'variables': [{'key': 'base_radius', 'low': 0.1, 'high': 0.3, 'step': 1}]},
     'variables[0].step: unknown key'),
    ({'objectives': ['energy']}, 'at least two objectives'),
    ({'objectives': ['energy', 'mass']}, "unknown objective 'mass'"),
    ({'objectives': ['energy', 'energy']}, "'energy' appears twice"),
    ({'workspace': {'z': [0.5, 0.4], 'roll': [0, 0], 'pitch': [0, 0], 'yaw': [10, 10]}},
     'workspace.z: lo 0.5 is above hi 0.4'),
    ({'budget': 3}, 'unknown key (known: variables, workspace, objectives)'),
])
def test_bad_spaces_are_refused_before_any_evaluation(files, tmp_path, capsys, change,
                                                      message):
    """Each names the entry; no output directory appears."""
    space = write_space(tmp_path / 'bad.yaml', **change)
    err = cli_error(design_argv(files, tmp_path / 'out', space), capsys)
    assert message in err and 'bad.yaml' in err
    assert not (tmp_path / 'out').exists()


def test_an_existing_output_directory_needs_resume(files, tmp_path, capsys):
    """DIR exists: refused (naming --resume); --resume without a checkpoint: refused."""
    (tmp_path / 'out').mkdir()
    assert '--resume' in cli_error(design_argv(files, tmp_path / 'out'), capsys)
    err = cli_error(design_argv(files, tmp_path / 'out', None, '--resume'), capsys)
    assert 'no checkpoint.pkl to resume from' in err


def test_an_unreachable_scheduler_is_refused(files, tmp_path, capsys):
    """Nothing listens on the port: refused within the timeout, nothing written."""
    argv = design_argv(files, tmp_path / 'out')[:-2] + ['--scheduler', 'tcp://127.0.0.1:9']
    err = cli_error(argv, capsys)
    assert '--scheduler tcp://127.0.0.1:9: no Dask scheduler answers' in err
    assert not (tmp_path / 'out').exists()
    assert main(argv + ['--workers', '2']) == 1
    assert 'exclude each other' in capsys.readouterr().err


def test_a_missing_study_library_is_refused_naming_it(files, tmp_path, capsys, monkeypatch):
    """Check pymoo not installed (its import hidden): refused naming it and how to install it."""
    real = design.importlib.util.find_spec
    monkeypatch.setattr(design.importlib.util, 'find_spec',
                        lambda name, *a: None if name == 'pymoo' else real(name, *a))
    err = cli_error(design_argv(files, tmp_path / 'out'), capsys)
    assert 'design needs pymoo, not installed here' in err and 'requirements.txt' in err
    assert 'Traceback' not in err and not (tmp_path / 'out').exists()


def test_a_workspace_no_design_reaches_stops_after_the_first_generation(files, tmp_path):
    """A z beyond every stroke: nothing feasible in the first generation; said, nothing left."""
    space = write_space(tmp_path / 'far.yaml', workspace={
        'z': [0.70, 0.75], 'roll': [0, 0], 'pitch': [0, 0], 'yaw': [10, 10], 'steps': 2})
    with pytest.raises(design.StudyError) as error:
        design.run_design(files['tasks'], tmp_path / 'out', space, budget=20,
                          cluster=InProcess(), stream=io.StringIO())
    text = str(error.value)
    assert 'no design of the first generation (8 evaluated) is feasible' in text
    assert "8 with a joint limit on the workspace's poses" in text
    assert not (tmp_path / 'out').exists()


def test_a_bad_task_row_is_refused_naming_its_line(files, tmp_path, capsys):
    """A row with x != 0: the file and line named before anything runs."""
    lines = Path(files['tasks'][0]).read_text().splitlines()
    header = lines[0].split(',')
    cells = lines[5].split(',')
    cells[header.index('qw')] = '2.0'
    lines[5] = ','.join(cells)
    bad = tmp_path / 'bad.csv'
    bad.write_text('\n'.join(lines) + '\n')
    argv = design_argv(files, tmp_path / 'out')
    argv[1] = str(bad)
    err = cli_error(argv, capsys)
    assert f'{bad}: line 6' in err and 'quaternion' in err


def test_named_variables_keep_the_angles_and_the_config_exactly():
    """base_radius and platform_radius scale x, y; the --config values give the robot back."""
    robot = read_yaml_file(ROBOT, 'robot')
    space = space_from_dict(SPACE, robot)
    values = space.values_of(robot)
    assert space.apply(robot, values) == robot
    moved = space.apply(robot, [0.25, 0.14, 0.008])
    for key, radius in (('base_points', 0.25), ('platform_points', 0.14)):
        old, new = (np.array(r['geometry'][key])[1:] for r in (robot, moved))
        assert np.allclose(np.hypot(new[:, 0], new[:, 1]).mean(), radius, rtol=1e-14)
        assert np.allclose(np.arctan2(new[:, 1], new[:, 0]), np.arctan2(old[:, 1], old[:, 0]))
    scale = 0.14 / values[1]
    assert moved['platform']['mass'] == pytest.approx(robot['platform']['mass'] * scale ** 2)
    assert moved['platform']['solid']['radius'] == pytest.approx(0.175 * scale)
    assert moved['actuator']['screw_lead'] == 0.008
    limits = space_from_dict(dict(SPACE, variables=[
        {'key': 'stroke_min', 'low': 0.3, 'high': 0.34},
        {'key': 'actuator.joint_limits.0.1', 'low': 0.55, 'high': 0.6}]), robot)
    out = limits.apply(robot, [0.31, 0.59])
    assert out['actuator']['joint_limits'] == [[0.31, 0.59]] + [[0.31, 0.58]] * 3


def test_every_objective_is_documented_with_its_unit():
    """OBJECTIVES: the names of the interface, size's units, worst_inverse_condition maximised."""
    assert list(OBJECTIVES) == SPACE['objectives']
    assert {OBJECTIVES[n][0] for n in OBJECTIVES} == {'N m', 'rpm', 'J', 'kg', ''}
    assert [n for n in OBJECTIVES if OBJECTIVES[n][1] < 0] == ['worst_inverse_condition']
    assert CONSTRAINTS == ('invalid', 'joints', 'singularity', 'motors')
    assert design.population_size(5000) == 100 and design.population_size(40) == 8
    assert math.isclose(design.population_size(400), 40)


def test_threads_of_one_worker_evaluate_alike(files):
    """Four threads at once (a dask worker with --nthreads 4): the results of one thread."""
    from concurrent.futures import ThreadPoolExecutor
    from upspru_dynamics.analysis.design_eval import evaluate_chunk, make_context
    inputs = design.load_inputs(files['tasks'], files['space'], motors=MOTORS)
    context = make_context(inputs.robot, inputs.space, inputs.tasks, inputs.motors)
    X = design.first_population(inputs, 16)
    alone = evaluate_chunk(context, X)
    with ThreadPoolExecutor(4) as pool:
        parts = list(pool.map(lambda c: evaluate_chunk(context, c), np.array_split(X, 8)))
    together = type(alone).concatenate(parts)
    assert np.array_equal(alone.objectives, together.objectives, equal_nan=True)
    assert np.array_equal(alone.constraints, together.constraints)
    assert np.array_equal(alone.motors, together.motors)


def test_a_payload_is_carried_and_may_be_a_variable(files, tmp_path):
    """A payload in the --config robot: in the torques (as size gives), not in the moving mass."""
    import yaml
    from upspru_dynamics.analysis.design_eval import evaluate_config, make_context
    robot = read_yaml_file(ROBOT, 'robot')
    robot['payload'] = {'mass': 1.5, 'com': [0.0, 0.0, 0.05], 'inertia': [0.01, 0.01, 0.015]}
    config = tmp_path / 'loaded.yaml'
    config.write_text(yaml.safe_dump(robot))
    space = write_space(tmp_path / 'space.yaml', variables=[
        {'key': 'payload.mass', 'low': 0.5, 'high': 3.0},
        {'key': 'actuator.screw_lead', 'low': 0.004, 'high': 0.02}])
    inputs = design.load_inputs(files['tasks'], space, config=config)
    context = make_context(inputs.robot, inputs.space, inputs.tasks)
    got = dict(zip(inputs.space.objectives, evaluate_config(context).objectives[0]))
    values, _, _ = reevaluate(config, files['tasks'], space)
    for name in SPACE['objectives']:
        assert got[name] == pytest.approx(values[name], rel=1e-9), name
    unloaded, _, _ = reevaluate(ROBOT, files['tasks'], files['space'])
    assert got['moving_mass'] == unloaded['moving_mass']
    assert got['peak_torque_central'] > 1.2 * unloaded['peak_torque_central']
    assert inputs.space.apply(inputs.robot, [2.0, 0.01])['payload']['mass'] == 2.0
