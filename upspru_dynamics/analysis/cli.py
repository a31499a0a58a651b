"""
Command line: ``python -m upspru_dynamics SUBCOMMAND`` (console script ``upspru_dynamics``).

Subcommands (doc/interface.md "Command line"): ``analyze``, ``example``,
``simulate``, ``size``, ``workspace``, ``trajectory``, ``singularity-map``,
``excite``, ``identify``, ``place``, ``design`` (doc/design.md). Setpoints and logs
may be ROS 2 bags (doc/bags.md). This module only parses and delegates to
``upspru_dynamics.analysis``. Any error ends the run with exit code 1
and one line ``upspru_dynamics: error: ...`` on stderr (no traceback);
usage errors exit with 2 (argparse). Every number an option takes is read
by a type that checks it (``_interval``, ``_integer_at_least``: finite,
within the core's max magnitude and the option's range); their ranges are
attributes the tests read (test/unit/test_cli_bad_input.py).
"""

import argparse
import math
import sys

from ..core.units import JOINT_NAMES

PROG = 'upspru_dynamics'


def _model(config):
    from ..core.model import RobotModel
    return RobotModel.from_yaml(config) if config else RobotModel.default()


def _wrote(summary, output):
    return f'wrote {", ".join(p.name for p in summary["paths"])} in {output}'


def _cmd_analyze(args):
    from .analyze import analyze_file
    summary = analyze_file(_model(args.config), args.setpoints, args.output, topic=args.topic)
    print(f'{args.output}: {summary["rows"]} rows')
    if summary['out_of_range']:
        print(f'{PROG}: warning: {summary["out_of_range"]} row(s) with a joint outside its '
              f'limits (first at {summary["unit"]} {summary["first_out_of_range_line"]} of '
              f'{args.setpoints})', file=sys.stderr)
    return 0


def _cmd_example(args):
    import time
    from .example import format_table5, run_example
    start = time.perf_counter()
    summary = run_example(args.output, _model(args.config), error=args.error)
    print(format_table5(summary['work']))
    print(f'{_wrote(summary, args.output)} ({summary["rows"]} rows) in '
          f'{time.perf_counter() - start:.2f} s')
    return 0


def _cmd_size(args):
    from .motors import load_catalog
    from .sizing import format_report, run_size
    motors = load_catalog(args.motors) if args.motors else None
    summary = run_size(args.setpoints, args.output, _model(args.config), motors,
                       topic=args.topic)
    print(format_report(summary, args.motors))
    print(_wrote(summary, args.output))
    for motion in summary['motions']:
        for text in motion.warnings:
            print(f'{PROG}: warning: {text}', file=sys.stderr)
    return 0


def _cmd_workspace(args):
    from .workspace import format_report, run_workspace
    summary = run_workspace(args.output, _model(args.config), z_steps=args.z_steps,
                            angle_steps=args.angle_steps, max_angle_deg=args.max_angle)
    print(format_report(summary))
    print(_wrote(summary, args.output))
    return 0


def _cmd_trajectory(args):
    from .csv_io import write_setpoints
    from ..core.trajectory import PointToPoint, sample_count

    def pose(values):
        z, roll, pitch, yaw = values
        return (z, math.radians(roll), math.radians(pitch), math.radians(yaw))

    sample_count(args.duration, args.rate, ('--duration', '--rate'))
    motion = PointToPoint(pose(args.start), pose(args.end), args.duration)
    t, states = motion.sample(args.rate)
    write_setpoints(args.output, t, states)
    print(f'{args.output}: {t.shape[0]} setpoints over {args.duration:g} s at {args.rate:g} Hz')
    return 0


def _cmd_singularity_map(args):
    from .singularity_map import plot_singularity_map, watchdog_thresholds
    thresholds = watchdog_thresholds(args.node_config)
    path, (warn, error, source) = plot_singularity_map(
        args.output, _model(args.config), args.z, args.yaw, extent_deg=args.extent,
        resolution=args.resolution, thresholds=thresholds)
    print(f'{path}: thresholds warn {warn:g}, error {error:g} from {source}')
    return 0


def _cmd_simulate(args):
    import time
    from .closed_loop import format_summary, simulate_file
    start = time.perf_counter()
    summary = simulate_file(_model(args.config), args.setpoints, args.output,
                            plant_model=_model(args.plant) if args.plant else None,
                            plot=args.plot, kp=args.kp, kd=args.kd,
                            feedforward=not args.no_feedforward, torque_limit=args.torque_limit,
                            topic=args.topic, bag=args.bag)
    result = summary['result']
    mode = 'PD alone (no feedforward)' if args.no_feedforward else 'feedforward + PD'
    print(f'{args.output}: {summary["rows"]} rows, {mode}, kp = {args.kp:g} N m/rad, '
          f'kd = {args.kd:g} N m s/rad, plant {args.plant or "= model"}')
    print(format_summary(result))
    if summary['other'] is not None:
        with_ff, without = (summary['other'], result) if args.no_feedforward else \
            (result, summary['other'])
        ratio = without.rms_error / with_ff.rms_error
        print(f'{args.plot}: RMS without / with feedforward: '
              + ', '.join(f'{r:,.0f}x' if r >= 10 else f'{r:.2f}x' for r in ratio))
    if summary['bag_counts']:
        print(f'{args.bag}: ' + ', '.join(f'{topic} ({count} messages)'
                                          for topic, count in summary['bag_counts'].items()))
    print(f'in {time.perf_counter() - start:.2f} s')
    return 0


def _cmd_excite(args):
    import time
    from .excite import DURATION, PAYLOAD_DURATION, run_excite
    start = time.perf_counter()
    duration = args.duration if args.duration is not None else (
        PAYLOAD_DURATION if args.payload else DURATION)
    summary = run_excite(args.output, _model(args.config), duration=duration,
                         rate=args.rate, seed=args.seed, evaluations=args.evaluations,
                         payload=args.payload)
    print(f'condition number: {summary["condition"]:.6g}')
    print(f'{args.output}: {summary["rows"]} setpoints over {duration:g} s at '
          f'{args.rate:g} Hz; min inverse condition {summary["min_inverse_condition"]:.4g}, '
          f'joints {summary["q_min"]:.4f}..{summary["q_max"]:.4f} m; in '
          f'{time.perf_counter() - start:.2f} s')
    return 0


def _cmd_identify(args):
    import time
    from .identify import format_payload_report, format_report, run_identify, \
        run_identify_payload
    start = time.perf_counter()
    run, report = (run_identify_payload, format_payload_report) if args.payload else (
        run_identify, format_report)
    extra = {} if args.payload else {'force': args.force}
    summary = run(args.log, args.output, args.config, topic=args.topic,
                  joint_names=args.joint_names, validate=args.validate, **extra)
    print(report(summary))
    print(f'{_wrote(summary, args.output)} in {time.perf_counter() - start:.2f} s')
    return 0


def _cmd_place(args):
    import time
    from .placement import format_report, run_place
    start = time.perf_counter()
    summary = run_place(args.task, args.output, _model(args.config), objective=args.objective,
                        seed=args.seed, topic=args.topic)
    print(format_report(summary))
    print(f'{_wrote(summary, args.output)} in {time.perf_counter() - start:.2f} s')
    return 0


def _cmd_design(args):
    from .design import format_report, run_design
    if args.workers is not None and args.scheduler is not None:
        raise ValueError('--workers and --scheduler exclude each other (the scheduler has '
                         'its own workers)')
    summary = run_design(args.tasks, args.output, args.space, config=args.config,
                         motors=args.motors, budget=args.budget, seed=args.seed,
                         workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                         topic=args.topic)
    print(format_report(summary))
    print(_wrote(summary, args.output))
    return 0


def _interval(low=None, high=None, open_low=False, open_high=False):
    """
    Make an argparse type: a finite number in the interval, |x| <= the core's max magnitude.

    ``low``/``high`` None: -/+ ``checks.MAX_MAGNITUDE`` (1e6: beyond it the
    core refuses any value, as results could overflow).
    """
    def parse(text):
        from ..core.checks import MAX_MAGNITUDE
        lo = -MAX_MAGNITUDE if low is None else low
        hi = MAX_MAGNITUDE if high is None else high
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        inside = (lo < value if open_low else lo <= value) and \
            (value < hi if open_high else value <= hi)
        if not inside:
            kind = ('a positive number' if open_low else 'a number >= 0') if lo == 0 else \
                'a number'
            raise argparse.ArgumentTypeError(
                f'must be {kind} in {"(" if open_low else "["}{lo:g}, {hi:g}'
                f'{")" if open_high else "]"}, got {text!r}')
        return value
    parse.bounds = (low, high, open_low, open_high)     # for the tests' bad values
    return parse


_fraction = _interval(0.0, 1.0, open_low=True, open_high=True)
_non_negative = _interval(0.0)
_positive = _interval(0.0, open_low=True)
_finite = _interval()


def _integer_at_least(minimum, maximum=None):
    """Make an argparse type: an integer >= ``minimum`` (and <= ``maximum``)."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum or (maximum is not None and value > maximum):
            most = '' if maximum is None else f' and <= {maximum}'
            raise argparse.ArgumentTypeError(f'must be an integer >= {minimum}{most}, got '
                                             f'{text!r}')
        return value
    parse.integers = (minimum, maximum)
    return parse


_at_least_two = _integer_at_least(2)
_positive_int = _integer_at_least(1)
_non_negative_int = _integer_at_least(0)


def _arg(*flags, **keywords):
    """Hold one ``add_argument`` call: its name or flags and its keywords."""
    return flags, keywords


def _output(metavar):
    """Return the required ``-o/--output`` argument, shown as ``metavar``."""
    return _arg('-o', '--output', required=True, metavar=metavar)


_SETPOINTS = _arg('setpoints', metavar='SETPOINTS.csv')
_RATE = _arg('--rate', type=_positive, default=1000.0, metavar='HZ',
             help='sampling rate [Hz] (default 1000)')
_TOPIC = _arg('--topic', metavar='T',
              help='setpoint topic when the input is a bag (rosbag2 directory, .mcap, '
              '.db3): a MultiDOFJointTrajectory topic (default setpoint/point, else '
              'setpoint/pose + setpoint/twist + setpoint/accel)')


def _command(name, func, summary, description, *arguments, config=True):
    """Describe a subcommand: its arguments in order, after ``--config`` if ``config``."""
    return {'name': name, 'func': func, 'summary': summary, 'description': description,
            'arguments': arguments, 'config': config}


def _commands():
    """Return the subcommands, in the order of the help (constants imported on demand)."""
    from . import workspace as grid
    from .excite import DURATION as EXCITE_DURATION, MAX_EVALUATIONS, \
        PAYLOAD_DURATION as EXCITE_PAYLOAD_DURATION
    from .singularity_map import DEFAULT_THRESHOLDS, MAX_RESOLUTION
    from ..core.identification import VALIDATE
    from ..core.simulation import DIVERGENCE_ERROR, KD, KP, TORQUE_LIMIT
    return (
        _command('analyze', _cmd_analyze, 'solve every row of a setpoint CSV',
                 'Solve every row of SETPOINTS.csv (columns: doc/interface.md) and write the '
                 'result CSV (full float precision).',
                 _SETPOINTS, _output('RESULT.csv'), _TOPIC),
        _command('example', _cmd_example, 'the reference example (doc/model.md §8)',
                 'Reference example: DIR/example.csv, DIR/work.csv, DIR/fig4.png..fig8.png; '
                 "prints the work table beside the paper's Table 5.",
                 _output('DIR'),
                 _arg('--error', type=_positive, default=1e-6, metavar='E',
                      help='allowed error of the work integral [J] (default 1e-6)')),
        _command('size', _cmd_size, 'motor sizing over setpoint files',
                 'Peak and RMS torque, peak speed and power, work per actuator over every '
                 'row of every file: DIR/sizing.csv; with --motors DIR/motors.csv (margins '
                 'of each motor, with its own rotor inertia) and a recommendation; '
                 'DIR/torque_speed.png.',
                 _arg('setpoints', nargs='+', metavar='SETPOINTS.csv'), _output('DIR'),
                 _arg('--motors', metavar='motors.yaml',
                      help='motor catalog (format: config/motors.example.yaml)'),
                 _TOPIC),
        _command('workspace', _cmd_workspace,
                 'reachable workspace and static holding torques (grid)',
                 'Grid over z (inside q0 limits), roll, pitch, yaw: DIR/workspace.csv '
                 '(reachable, inverse condition, static torques), '
                 'DIR/workspace_reachable.png, DIR/workspace_torque.png; prints the worst '
                 'static torque per actuator.',
                 _output('DIR'),
                 _arg('--z-steps', type=_at_least_two, default=grid.Z_STEPS, metavar='N',
                      help=f'grid points over z (default {grid.Z_STEPS})'),
                 _arg('--angle-steps', type=_at_least_two, default=grid.ANGLE_STEPS,
                      metavar='N', help='grid points over each of roll, pitch, yaw '
                      f'(default {grid.ANGLE_STEPS})'),
                 _arg('--max-angle', type=_interval(0.0, 180.0, open_low=True),
                      default=grid.MAX_ANGLE, metavar='DEG',
                      help=f'roll, pitch and yaw from -DEG to DEG (default {grid.MAX_ANGLE:g})')),
        _command('trajectory', _cmd_trajectory,
                 'write a setpoint CSV for a point-to-point motion',
                 '7th-order rest-to-rest motion between two poses (z [m], roll, pitch, yaw '
                 '[deg]; R = Rz(yaw) Ry(pitch) Rx(roll)).',
                 *(_arg(pose, nargs=4, type=_finite, required=True,
                        metavar=('Z', 'ROLL', 'PITCH', 'YAW')) for pose in ('--start', '--end')),
                 _arg('--duration', type=_positive, required=True, metavar='SECONDS'),
                 _RATE, _output('SETPOINTS.csv'), config=False),
        _command('singularity-map', _cmd_singularity_map,
                 'inverse condition number over roll x pitch (PNG)',
                 'Inverse condition number of J_n over roll x pitch at height Z and yaw, with '
                 'the watchdog thresholds as contours.',
                 _output('FILE.png'),
                 _arg('--z', type=_positive, required=True, metavar='Z', help='height [m]'),
                 _arg('--yaw', type=_finite, required=True, metavar='DEG', help='yaw [deg]'),
                 _arg('--extent', type=_interval(0.0, 90.0, True, True), default=30.0,
                      metavar='DEG', help='roll and pitch from -DEG to DEG (default 30)'),
                 _arg('--resolution', type=_integer_at_least(3, MAX_RESOLUTION), default=121,
                      metavar='N', help=f'grid points per axis (default 121, at most '
                      f'{MAX_RESOLUTION})'),
                 _arg('--node-config', metavar='dynamics_node.yaml',
                      help='node parameter file for the thresholds (default: the packaged '
                      'config/dynamics_node.yaml, else {:g} / {:g})'.format(
                          *DEFAULT_THRESHOLDS))),
        _command('simulate', _cmd_simulate,
                 'closed loop: servo drives on a simulated robot (doc/model.md §9)',
                 'Each setpoint row is a command to one servo drive per motor: tau = tau_ff '
                 '+ KP (G q_ref - G q) + KD (G qd_ref - G qd), clamped to +-T and held until '
                 'the next row, on a simulated robot (RK4) that starts at row 0. Writes the '
                 'plant and the error per row; prints RMS and max |error| per actuator. A '
                 'loop whose state stops being finite or whose error passes '
                 f'{DIVERGENCE_ERROR:g} m is reported as diverged (no file).',
                 _SETPOINTS, _output('RESULT.csv'),
                 _arg('--plant', metavar='plant.yaml',
                      help='robot file of the simulated plant (default: the --config model)'),
                 _arg('--kp', type=_non_negative, default=KP, metavar='KP',
                      help=f'drive position gain on the motor angle [N m/rad] (default {KP:g})'),
                 _arg('--kd', type=_non_negative, default=KD, metavar='KD',
                      help=f'drive velocity gain [N m s/rad] (default {KD:g}; the defaults '
                      'are stable at 1 kHz on the packaged robot)'),
                 _arg('--no-feedforward', action='store_true',
                      help='drives without the model torque (PD alone)'),
                 _arg('--torque-limit', type=_positive, default=TORQUE_LIMIT, metavar='T',
                      help=f'drive torque limit [N m] (default {TORQUE_LIMIT:g})'),
                 _arg('--plot', metavar='FIG.png',
                      help='error of each actuator over time, with and without feedforward'),
                 _arg('--bag', metavar='OUT',
                      help='also write the run as a ROS 2 bag (MCAP) directory OUT: '
                      'actuator/command, joint_states, sim/platform_pose'),
                 _TOPIC),
        _command('excite', _cmd_excite,
                 'an excitation motion for identification (setpoint CSV)',
                 'A periodic Fourier-series motion of z, roll, pitch and yaw, optimised for '
                 'the condition number of the stacked regressor, inside the joint limits by '
                 'the watchdog margin, away from the singularity, at rest at both ends. '
                 'Prints the condition number.',
                 _output('MOTION.csv'),
                 _arg('--duration', type=_positive, default=None, metavar='S',
                      help=f'duration [s] (default {EXCITE_DURATION:g}; with --payload '
                      f'{EXCITE_PAYLOAD_DURATION:g})'),
                 _arg('--payload', action='store_true',
                      help="conditioned for a payload's ten parameters (the platform's "
                      "columns) instead of the robot's base parameters"),
                 _RATE,
                 _arg('--seed', type=_non_negative_int, default=0, metavar='N',
                      help="seed of the optimiser's starting point (default 0)"),
                 _arg('--evaluations', type=_positive_int, default=None, metavar='N',
                      help='cost evaluations the optimiser may spend (default: its full '
                      f'budget, {MAX_EVALUATIONS}; fewer: quicker, a less well-conditioned '
                      'motion)')),
        _command('identify', _cmd_identify,
                 "the robot's dynamic parameters from a log of q and tau",
                 'Identify the base parameters from a log (CSV with t, q0..q3, tau0..tau3, '
                 'or a bag of JointState) by filtered differentiation and weighted least '
                 'squares; writes DIR/robot_identified.yaml, DIR/identification.csv, '
                 'DIR/residuals.png; prints rank, condition number and the held-out RMS '
                 'torque error per actuator.',
                 _arg('log', metavar='LOG'), _output('DIR'),
                 _arg('--topic', metavar='T',
                      help='JointState topic of a bag log (default joint_states)'),
                 _arg('--joint-names', nargs=4, default=list(JOINT_NAMES),
                      metavar=('A', 'B', 'C', 'D'),
                      help='joint names of actuators 0..3 in a bag (default '
                      f'{" ".join(JOINT_NAMES)})'),
                 _arg('--force', action='store_true',
                      help='write the identified model even when it predicts the held-out '
                      'part worse than the nominal one by more than the noise'),
                 _arg('--payload', action='store_true',
                      help="the payload alone, the robot's own parameters as configured "
                      '(a payload: in --config is the prior): writes DIR/payload.yaml, '
                      'DIR/payload.csv, DIR/residuals.png'),
                 _arg('--validate', type=_fraction, default=VALIDATE, metavar='FRACTION',
                      help='last fraction of the log held out for validation (default '
                      f'{VALIDATE:g})')),
        _command('place', _cmd_place,
                 'the rigid offset of a task that minimises its torques or energy',
                 'Move the whole task by (dz, roll, pitch, yaw) about A0 to minimise the mean '
                 "over the actuators of the placed task's peak torque, RMS torque or energy "
                 "relative to the task's own, with every row reachable (scipy's differential "
                 'evolution, seeded): DIR/placed.csv (a setpoint CSV), DIR/placement.csv, '
                 'DIR/placement.png; prints the offset and the change per actuator.',
                 _arg('task', metavar='TASK'), _output('DIR'),
                 _arg('--objective', choices=('peak', 'rms', 'energy'), default='peak',
                      help='what to minimise (default peak)'),
                 _arg('--seed', type=_non_negative_int, default=0, metavar='N',
                      help='seed of the optimiser (default 0)'),
                 _TOPIC),
        _command('design', _cmd_design,
                 'multi-objective dimensional synthesis (NSGA-II on Dask)',
                 'Search the variables of SPACE.yaml for the Pareto front of its objectives '
                 'over every task, with the required workspace and every task row reachable '
                 "(and, with --motors, a motor of the catalog fitting every actuator): pymoo's "
                 'NSGA-II, evaluations on a Dask cluster; DIR/pareto.csv, DIR/designs/NNN.yaml, '
                 'DIR/history.csv, DIR/pareto.png, a checkpoint after each generation.',
                 _arg('tasks', nargs='+', metavar='TASK'), _output('DIR'),
                 _arg('--space', required=True, metavar='SPACE.yaml',
                      help='design space: variables, workspace, objectives (doc/design.md)'),
                 _arg('--motors', metavar='motors.yaml',
                      help='motor catalog (format: config/motors.example.yaml)'),
                 _arg('--budget', type=_integer_at_least(10), default=2000, metavar='N',
                      help='design evaluations (default 2000)'),
                 _arg('--seed', type=_non_negative_int, default=0, metavar='N',
                      help='seed of the optimiser (default 0): the same seed, the same front'),
                 _arg('--workers', type=_positive_int, default=None, metavar='N',
                      help='worker processes of the local Dask cluster (default: the cores)'),
                 _arg('--scheduler', metavar='ADDRESS',
                      help='use a running Dask cluster (e.g. tcp://HOST:8786) instead'),
                 _arg('--resume', action='store_true',
                      help='continue the stopped study in DIR from its checkpoint'),
                 _TOPIC),
    )


def build_parser():
    """
    Build the argument parser (sub-commands and their options).

    ``parser.subcommands``: name -> its parser, whose ``options`` are the
    actions of its arguments in order (``--config`` first where it takes
    one): what the tests and the docs' check walk.
    """
    parser = argparse.ArgumentParser(
        prog=PROG, description='Feedforward inverse dynamics of the 3UPS-PRU parallel robot: '
        'analysis tools (SI units; angles on the command line in degrees).')
    sub = parser.add_subparsers(dest='command', metavar='SUBCOMMAND', required=True)
    parser.subcommands = {}
    for command in _commands():
        p = sub.add_parser(command['name'], help=command['summary'],
                           description=command['description'])
        p.set_defaults(func=command['func'])
        p.options = [p.add_argument('--config', metavar='robot.yaml', help='robot model file '
                                    '(default: the packaged config/robot.yaml)')
                     ] if command['config'] else []
        p.options += [p.add_argument(*flags, **keywords)
                      for flags, keywords in command['arguments']]
        parser.subcommands[command['name']] = p
    return parser


def main(argv=None):
    """Run the command line; returns the exit code (0 ok, 1 error, 2 usage)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted', file=sys.stderr)
        return 130
    except OSError as exc:
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'{PROG}: error: {where}{exc.strerror or exc}', file=sys.stderr)
        return 1
    except (ValueError, RuntimeError) as exc:
        text = ' '.join(str(exc).split())
        print(f'{PROG}: error: {text}', file=sys.stderr)
        return 1
    except MemoryError:
        print(f'{PROG}: error: out of memory', file=sys.stderr)
        return 1
    except Exception as exc:          # a bug: still one line (the input checks missed it)
        text = ' '.join(str(exc).split())
        print(f'{PROG}: error: internal error ({type(exc).__name__}: {text}); please report '
              'it with the command line', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
