"""
Bad input to any subcommand ends in one error line (property-based, with hypothesis).

Broken setpoint CSVs and logs, robot YAMLs, motor catalogs, node parameter
files, truncated bags and option values are generated from good ones; each
is run in-process (``cli.main``) and must end with a non-zero exit, exactly
one stderr line ``upspru_dynamics: error: ...`` (for an option's value:
argparse's usage error naming the option, exit 2), no traceback, warning
or numpy repr, and nothing written (the work directory holds what it held).
Every subcommand of the parser is covered, and every option with a typed
value (its declared range gives the bad values).

``UPSPRU_CLI_FUZZ_EXAMPLES=N`` runs N random examples per test (``make
fuzz-cli``); by default a few, the same ones every run.
"""

import contextlib
import copy
import csv
import io
import math
import os
from pathlib import Path
import re
import shutil
import tempfile
import warnings

from hypothesis import given, HealthCheck, settings, strategies as st
import pytest
from upspru_dynamics.analysis.cli import build_parser, main, PROG
from upspru_dynamics.analysis.closed_loop import simulate_file
from upspru_dynamics.analysis.csv_io import write_setpoints
from upspru_dynamics.analysis.identify import LOG_COLUMNS
from upspru_dynamics.core.csv_table import SETPOINT_COLUMNS, SETPOINT_REQUIRED
from upspru_dynamics.core.model import RobotModel
from upspru_dynamics.core.trajectory import PointToPoint
import yaml

REPO = Path(__file__).resolve().parents[2]
#: The design space the design command lines use.
SPACE = REPO / 'config' / 'design_space.example.yaml'
FUZZ = int(os.environ.get('UPSPRU_CLI_FUZZ_EXAMPLES', '0'))
SETTINGS = settings(max_examples=FUZZ or 12, deadline=None, derandomize=not FUZZ,
                    database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])
#: What must never be printed: a traceback, a numpy repr, the net for unforeseen errors.
FORBIDDEN = re.compile(r'Traceback|np\.[a-z_]+[0-9]*\(|array\(|internal error|Warning')
#: Cell texts float() refuses (no parenthesis: FORBIDDEN looks for reprs).
TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='()'),
               max_size=12)
NON_NUMERIC = TEXT.filter(lambda text: not _is_float(text))
NON_FINITE = st.sampled_from(['nan', 'NaN', '-nan', 'inf', '-inf', 'Infinity', '1e309'])
HUGE = st.sampled_from(['1e308', '-1e308', '1e7', '-3e6', '1.7976931348623157e308'])
#: Byte sequences that are not UTF-8.
NOT_UTF8 = st.sampled_from([b'\xff', b'\xfe\xff', b'\xc3\x28', b'\xe9', b'\x80'])
BOM = b'\xef\xbb\xbf'


def _is_float(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


# --- the good inputs, written once per test process ---------------------------------------


@pytest.fixture(scope='module')
def good(tmp_path_factory):
    """Good inputs: setpoints (CSV, bag), a log (CSV, bag), a robot, motors, node YAML."""
    root = tmp_path_factory.mktemp('good')
    t, states = PointToPoint((0.42, 0.0, 0.0, 0.1), (0.44, 0.05, -0.03, 0.15), 0.02).sample(1000)
    write_setpoints(root / 'sp.csv', t, states)
    model = RobotModel.default()
    simulate_file(model, root / 'sp.csv', root / 'run.csv', bag=root / 'run_bag')
    from upspru_dynamics.analysis.bags import write_setpoint_bag
    write_setpoint_bag(root / 'sp_bag', t, states)
    # a log of 201 samples over 1 s (the least identify takes), other columns ignored
    lt, ls = PointToPoint((0.42, 0.0, 0.0, 0.1), (0.45, 0.05, -0.03, 0.2), 1.0).sample(200)
    sol = model.solve_batch(ls, parts=False)
    header = ['t', 'z'] + [f'{name}{i}' for i in range(4) for name in ('q', 'tau')]
    rows = [[repr(float(lt[k])), repr(float(ls.data[k, 2]))]
            + [repr(float(v)) for i in range(4) for v in (sol.q[k, i], sol.tau[k, i])]
            for k in range(lt.shape[0])]
    robot = yaml.safe_load((REPO / 'config' / 'robot.example-true.yaml').read_text())
    robot['payload'] = {'mass': 0.5, 'com': [0.0, 0.01, 0.03], 'inertia': [1e-3, 1e-3, 2e-3]}
    (root / 'robot.yaml').write_text(yaml.safe_dump(robot))
    assert RobotModel.from_yaml(root / 'robot.yaml').payload
    sp_text = (root / 'sp.csv').read_text().splitlines()
    return Inputs({
        'root': root,
        'setpoints': root / 'sp.csv',
        'setpoint_table': Table(([c.strip() for c in sp_text[0].split(',')],
                                 [line.split(',') for line in sp_text[1:]])),
        'log_table': Table((header, rows)),
        'log': _write_table(root / 'log.csv', header, rows),
        'robot': robot,
        'robot_file': root / 'robot.yaml',
        'motors': yaml.safe_load((REPO / 'config' / 'motors.example.yaml').read_text()),
        'node': yaml.safe_load((REPO / 'config' / 'dynamics_node.yaml').read_text()),
        'setpoint_bag': root / 'sp_bag',
        'log_bag': root / 'run_bag',
    })


class Inputs(dict):
    """The good inputs by name (shown short in hypothesis' reports)."""

    def __repr__(self):
        return f'<good inputs in {self["root"]}>'


class Table(tuple):
    """(header, rows) of a good CSV file (shown short in hypothesis' reports)."""

    def __repr__(self):
        return f'<{len(self[1])} rows of {", ".join(self[0])}>'


def _write_table(path, header, rows):
    """Write a CSV (header, rows of cell texts) as ``_csv_bytes``; returns ``path``."""
    path.write_bytes(_csv_bytes(header, rows))
    return path


# --- the check -------------------------------------------------------------------------------


def refused(argv, work, usage=None):
    """
    Run ``argv`` in-process and check the refusal; ``work`` must hold afterwards what it held.

    ``usage``: the option whose value argparse refuses (exit 2), else a
    refusal of the command itself (exit 1, one line).
    """
    before = sorted(p.relative_to(work) for p in work.rglob('*'))
    err = io.StringIO()
    with warnings.catch_warnings(record=True) as caught, \
            contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter('always')
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    text = err.getvalue()
    lines = text.splitlines()
    command = ' '.join(map(str, argv))
    caught = [w for w in caught if not issubclass(w.category, DeprecationWarning)]  # imports
    assert not FORBIDDEN.search(text), f'{command}\n{text}'
    assert not caught, f'{command}: warnings {[str(w.message) for w in caught]}\n{text}'
    if usage:
        assert code == 2 and lines and lines[-1].startswith(
            f'{PROG} {argv[0]}: error: argument {usage}'), f'{command} -> {code}\n{text}'
    else:
        assert code == 1, f'{command} -> exit {code}\n{text}'
        assert len(lines) == 1 and lines[0].startswith(f'{PROG}: error: '), \
            f'{command}\n{text}'
    after = sorted(p.relative_to(work) for p in work.rglob('*'))
    assert after == before, f'{command} wrote {sorted(set(after) - set(before))}'
    return lines[-1]


@contextlib.contextmanager
def workdir(good):
    """Give one example a fresh directory (hypothesis reuses a test's tmp_path)."""
    path = Path(tempfile.mkdtemp(dir=good['root']))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


# --- broken CSV files ----------------------------------------------------------------------

#: How a table is broken. Logs ignore unknown columns, so they have none of that kind.
SETPOINT_BREAKS = ('missing', 'duplicated', 'unknown', 'non_numeric', 'non_finite', 'huge',
                   'not_increasing', 'gap', 'ragged', 'no_rows', 'empty', 'junk', 'not_utf8',
                   'infeasible')
LOG_BREAKS = ('missing', 'duplicated', 'non_numeric', 'non_finite', 'huge', 'not_increasing',
              'gap', 'ragged', 'no_rows', 'empty', 'junk', 'not_utf8', 'too_short',
              'unreachable')


@st.composite
def broken_csv(draw, table, required, breaks, known=None):
    """Bytes of a CSV file broken in one to three ways (and maybe with a byte order mark)."""
    header, rows = list(table[0]), [list(r) for r in table[1]]
    kinds = draw(st.lists(st.sampled_from(breaks), min_size=1, max_size=3))
    whole = shorter = None
    for kind in kinds:
        needed = [k for k, name in enumerate(header) if name in required]
        if not needed and kind not in ('junk', 'empty', 'not_utf8'):
            continue                        # an earlier break took the columns
        col = draw(st.sampled_from(needed)) if needed else 0
        row = draw(st.integers(0, len(rows) - 1)) if rows else 0
        if kind == 'missing':                   # every copy of the column
            keep = [k for k, name in enumerate(header) if name != header[col]]
            header = [header[k] for k in keep]
            rows = [[r[k] for k in keep if k < len(r)] for r in rows]    # a ragged row stays
        elif kind == 'duplicated':
            header.insert(col + 1, header[col])
            rows = [r[:col + 1] + r[col:] for r in rows]
        elif kind == 'unknown':
            name = draw(TEXT.filter(lambda n: n.strip() not in known))
            header.append(name)
            rows = [r + ['0'] for r in rows]
        elif kind in ('non_numeric', 'non_finite', 'huge') and rows and col < len(rows[row]):
            rows[row][col] = draw({'non_numeric': NON_NUMERIC, 'non_finite': NON_FINITE,
                                   'huge': HUGE}[kind])
        elif kind in ('not_increasing', 'gap') and len(rows) > 3 and 't' in header \
                and all(_is_float(x[header.index('t')]) for x in rows):
            k = header.index('t')
            r = draw(st.integers(1, len(rows) - 1))
            t = [float(x[k]) for x in rows]
            if kind == 'not_increasing':
                rows[r][k] = repr(t[r - 1] - draw(st.sampled_from([0.0, 1e-9, 0.5, 1e3])))
            else:                               # t[1] - t[0]: the median step
                shift = draw(st.floats(1.1e3, 1e8)) * (t[1] - t[0])
                for x in rows[r:]:
                    x[k] = repr(float(x[k]) + shift)
        elif kind == 'ragged' and rows:         # one way only: two would cancel
            shorter = draw(st.booleans()) if shorter is None else shorter
            rows[row] = rows[row][:-1] if shorter else rows[row] + ['0']
        elif kind == 'no_rows':
            rows = []
        elif kind == 'too_short':
            rows = rows[:draw(st.integers(1, 199))]
        elif kind == 'infeasible' and rows:     # not a unit quaternion, or too fast
            name = draw(st.sampled_from(['qx', 'qw', 'vz']))
            if name in header and header.index(name) < len(rows[row]):
                rows[row][header.index(name)] = {'qx': '0.9', 'qw': '2.0', 'vz': '3e6'}[name]
        elif kind == 'unreachable' and rows:
            name = draw(st.sampled_from(['q1', 'q2', 'q3']))
            if name in header and header.index(name) < len(rows[row]):
                rows[row][header.index(name)] = draw(st.sampled_from(['5.0', '0.01', '-0.4']))
        elif kind == 'empty':
            whole = draw(st.sampled_from([b'', b'\n', b'\n\n  \n', b' , ,\n']))
        elif kind == 'junk':
            whole = draw(st.binary(min_size=1, max_size=64))
        elif kind == 'not_utf8':
            whole = None
    text = whole if whole is not None else _csv_bytes(header, rows)
    if 'not_utf8' in kinds:
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(NOT_UTF8) + text[at:]
    if draw(st.booleans()):
        text = BOM + text
    return text


def _csv_bytes(header, rows):
    """Return the UTF-8 bytes of a CSV file (cells quoted where the csv module needs it)."""
    out = io.StringIO()
    csv.writer(out, lineterminator='\n').writerows([header] + rows)
    return out.getvalue().encode('utf-8')


def setpoint_commands(path, work, good):
    """Every command that reads a setpoint file, with ``path`` as one (outputs in ``work``)."""
    return [['analyze', path, '-o', work / 'out.csv'],
            ['simulate', path, '-o', work / 'out.csv', '--plot', work / 'error.png',
             '--bag', work / 'out_bag'],
            ['size', good['setpoints'], path, '-o', work / 'sizing']]


def log_commands(path, work):
    """Every command that reads a log, with ``path`` as the log."""
    return [['identify', path, '-o', work / 'identified'],
            ['identify', '--payload', path, '-o', work / 'payload']]


@SETTINGS
@given(data=st.data())
def test_a_broken_setpoint_csv_is_refused_by_every_reader(good, data):
    known = set(SETPOINT_COLUMNS)
    text = data.draw(broken_csv(good['setpoint_table'], SETPOINT_REQUIRED, SETPOINT_BREAKS,
                                known))
    with workdir(good) as work:
        (work / 'in.csv').write_bytes(text)
        for argv in setpoint_commands(work / 'in.csv', work, good):
            refused(argv, work)


@SETTINGS
@given(data=st.data())
def test_a_broken_log_is_refused_by_identify(good, data):
    text = data.draw(broken_csv(good['log_table'], LOG_COLUMNS, LOG_BREAKS))
    with workdir(good) as work:
        (work / 'log.csv').write_bytes(text)
        for argv in log_commands(work / 'log.csv', work):
            refused(argv, work)


def test_a_byte_order_mark_is_read_as_utf8(good, tmp_path):
    """Excel's "CSV UTF-8" starts with a byte order mark: the same file as without it."""
    for name in ('setpoints', 'log'):
        plain = good[name].read_bytes()
        (tmp_path / f'{name}.csv').write_bytes(BOM + plain)
    assert main(['analyze', str(tmp_path / 'setpoints.csv'), '-o', str(tmp_path / 'a.csv')]) == 0
    assert main(['analyze', str(good['setpoints']), '-o', str(tmp_path / 'b.csv')]) == 0
    assert (tmp_path / 'a.csv').read_bytes() == (tmp_path / 'b.csv').read_bytes()
    from upspru_dynamics.analysis.identify import read_log
    with_bom, without = read_log(tmp_path / 'log.csv'), read_log(good['log'])
    assert (with_bom.q == without.q).all() and (with_bom.lines == without.lines).all()


@pytest.mark.parametrize('kind, place, problem', [
    ('t', -1, "column 't': t = 1000.0 is"),                 # a last t mistyped as 1000
    ('t', 5, "column 't': t = 1e+308 s is beyond"),
    ('q1', 70, "column 'q1': value 1e+308 is too large"),
    ('q1', 100, "column 'q1': unreachable lengths"),
])
def test_a_log_error_names_the_line_of_the_file(good, tmp_path, capsys, kind, place, problem):
    """Refuse at the line where the value is (the header is line 1)."""
    header, rows = good['log_table']
    rows = [list(r) for r in rows]
    value = {'t': '1000' if place == -1 else '1e308', 'q1': '1e308' if place == 70 else '5'}
    rows[place][header.index(kind)] = value[kind]
    path = _write_table(tmp_path / 'log.csv', header, rows)
    line = refused(['identify', path, '-o', tmp_path / 'out'], tmp_path)
    assert f'line {len(rows) + 1 if place == -1 else place + 2}, {problem}' in line, line
    if place == -1:
        assert 'median step 0.005 s' in line


# --- broken YAML files ---------------------------------------------------------------------

#: Robot YAML keys whose value may be zero, and the keys that may be left out.
ZERO_ALLOWED = {'gravity', 'com_offset', 'inner_radius', 'rotor_inertia', 'coulomb', 'viscous'}
OPTIONAL = {'friction', 'payload', 'com', 'inertia'}
#: Values no number, list of numbers or name of a file takes (text: where a number is due).
NOT_TEXT = [-1, -1e-9, math.nan, math.inf, -math.inf, 1e308, -1e308, {}, True, [1.0, 'x']]
BAD_VALUES = st.sampled_from(NOT_TEXT + ['abc', '', '5 furlongs'])
FILE_KINDS = ('value', 'zero', 'unknown_key', 'missing_key', 'text', 'own')


def _leaves(node, path=()):
    """Paths of the values in nested mappings (a list of numbers is one value)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, path + (key,))
    elif isinstance(node, list) and node and not all(isinstance(v, (int, float, str))
                                                     for v in node):
        for k, value in enumerate(node):
            yield from _leaves(value, path + (k,))
    else:
        yield path


def _mappings(node, path=()):
    if isinstance(node, dict):
        yield path
        for key, value in node.items():
            yield from _mappings(value, path + (key,))
    elif isinstance(node, list):
        for k, value in enumerate(node):
            yield from _mappings(value, path + (k,))


def _at(node, path):
    for key in path:
        node = node[key]
    return node


@st.composite
def broken_yaml(draw, data, kinds=FILE_KINDS, zero_allowed=ZERO_ALLOWED, optional=OPTIONAL,
                own=None):
    """
    Bytes of a YAML file broken in one way: a value, a key, the text, or ``own(draw, data)``.

    ``zero_allowed``, ``optional``: keys whose zero or absence is no break.
    """
    data = copy.deepcopy(data)
    kind = draw(st.sampled_from([k for k in kinds if k != 'own' or own]))
    leaves = list(_leaves(data))
    if kind == 'value':
        path = draw(st.sampled_from(leaves))
        text_is_good = isinstance(_at(data, path), str)       # a name: any text would do
        _at(data, path[:-1])[path[-1]] = draw(st.sampled_from(NOT_TEXT) if text_is_good
                                              else BAD_VALUES)
    elif kind == 'zero':
        path = draw(st.sampled_from([p for p in leaves if not set(map(str, p)) & zero_allowed
                                     and isinstance(_at(data, p), (int, float))]))
        _at(data, path[:-1])[path[-1]] = 0
    elif kind == 'unknown_key':
        node = _at(data, draw(st.sampled_from(list(_mappings(data)))))
        node[draw(TEXT.filter(lambda k: k.strip() and k not in node))] = 1.0
    elif kind == 'missing_key':
        path = draw(st.sampled_from([p for p in leaves if not set(map(str, p)) & optional]))
        del _at(data, path[:-1])[path[-1]]
    elif kind == 'own':
        own(draw, data)
    if kind != 'text':
        return yaml.safe_dump(data, allow_unicode=True).encode('utf-8')
    text = yaml.safe_dump(data).encode('utf-8')
    how = draw(st.sampled_from(['junk', 'syntax', 'repeated', 'empty', 'list', 'not_utf8']))
    if how == 'junk':
        return draw(st.binary(min_size=1, max_size=64).filter(lambda b: not _yaml_mapping(b)))
    if how == 'syntax':
        return text + draw(st.sampled_from([b'a: [1, 2\n', b'\tb: 1\n', b'c: d: e\n',
                                            b'e: *nowhere\n']))
    if how == 'repeated':
        return text + text.split(b'\n')[0] + b'\n'
    if how == 'empty':
        return b''
    if how == 'list':
        return b'- 1\n- 2\n'
    at = draw(st.integers(0, len(text)))
    return text[:at] + draw(NOT_UTF8) + text[at:]


def _yaml_mapping(raw):
    """Whether ``raw`` happens to be YAML of a mapping (junk must not be)."""
    try:
        return isinstance(yaml.safe_load(raw.decode('utf-8')), dict)
    except (UnicodeDecodeError, yaml.YAMLError):
        return False


def config_commands(path, work, good):
    """Every command that reads a robot YAML, with ``path`` as it (``--config``, ``--plant``)."""
    sp, log = good['setpoints'], good['log']
    return [['analyze', sp, '-o', work / 'out.csv', '--config', path],
            ['example', '-o', work / 'example', '--config', path],
            ['size', sp, '-o', work / 'sizing', '--config', path],
            ['workspace', '-o', work / 'ws', '--z-steps', '2', '--angle-steps', '2',
             '--config', path],
            ['singularity-map', '-o', work / 'map.png', '--z', '0.45', '--yaw', '0',
             '--config', path],
            ['simulate', sp, '-o', work / 'out.csv', '--config', path],
            ['simulate', sp, '-o', work / 'out.csv', '--plant', path],
            ['excite', '-o', work / 'motion.csv', '--evaluations', '1', '--config', path],
            ['identify', log, '-o', work / 'identified', '--config', path],
            ['identify', '--payload', log, '-o', work / 'payload', '--config', path],
            ['place', sp, '-o', work / 'placed', '--config', path],
            ['design', sp, '-o', work / 'design', '--space', SPACE, '--budget', '10',
             '--workers', '1', '--config', path]]


@SETTINGS
@given(data=st.data())
def test_a_broken_robot_yaml_is_refused_naming_the_file(good, data):
    text = data.draw(broken_yaml(good['robot'], kinds=FILE_KINDS[:-1]))
    with workdir(good) as work:
        (work / 'robot.yaml').write_bytes(text)
        for argv in config_commands(work / 'robot.yaml', work, good):
            line = refused(argv, work)
            assert 'robot.yaml' in line, line


def _motor_break(draw, data):
    """Break a catalog its own way: a repeated name, peak torque below rated, no motors."""
    motors = data['motors']
    how = draw(st.sampled_from(['same_name', 'peak_below', 'none']))
    if how == 'same_name':
        motors[1]['name'] = motors[0]['name']
    elif how == 'peak_below':
        motors[0]['peak_torque'] = motors[0]['rated_torque'] / 2.0
    else:
        data['motors'] = []


@SETTINGS
@given(data=st.data())
def test_a_broken_motor_catalog_is_refused(good, data):
    text = data.draw(broken_yaml(good['motors'], zero_allowed={'rotor_inertia'}, optional=set(),
                                 own=_motor_break))
    with workdir(good) as work:
        (work / 'motors.yaml').write_bytes(text)
        line = refused(['size', good['setpoints'], '-o', work / 'sizing', '--motors',
                        work / 'motors.yaml'], work)
        assert 'motors.yaml' in line, line


def _node_break(draw, data):
    """Break a node file its own way: a type the node refuses, bad thresholds, no section."""
    (name,) = data
    params = data[name]['ros__parameters']
    how = draw(st.sampled_from(['type', 'thresholds', 'section']))
    if how == 'type':
        path = draw(st.sampled_from(list(_leaves(params))))
        value = _at(params, path)
        _at(params, path[:-1])[path[-1]] = {bool: 'yes', int: 1.5, float: 'abc', str: 1.5,
                                            list: 1.5}[type(value)]
    elif how == 'thresholds':
        params['watchdog']['warn_threshold'], params['watchdog']['error_threshold'] = draw(
            st.sampled_from([(0.004, 0.01), (0.0, 0.004), (1.5, 0.004), (0.01, -0.1),
                             (0.01, 0.01)]))
    else:
        data[name] = {'ros_parameters': params}


@SETTINGS
@given(data=st.data())
def test_a_broken_node_parameter_file_is_refused(good, data):
    """Every parameter has a default: a zero or a left-out key can be right, so neither is here."""
    text = data.draw(broken_yaml(good['node'], kinds=('unknown_key', 'text', 'own'),
                                 own=_node_break))
    with workdir(good) as work:
        (work / 'node.yaml').write_bytes(text)
        line = refused(['singularity-map', '-o', work / 'map.png', '--z', '0.45', '--yaw', '0',
                        '--node-config', work / 'node.yaml'], work)
        assert 'node.yaml' in line, line


# --- broken bags ---------------------------------------------------------------------------


@st.composite
def truncated_bag(draw, bag, work, as_file):
    """Copy ``bag`` with its storage file cut short; return the directory or the file."""
    (storage,) = list(Path(bag).glob('*.mcap'))
    size = storage.stat().st_size
    keep = draw(st.integers(0, size - 1))
    target = work / 'cut_bag'
    shutil.copytree(bag, target)
    cut = target / storage.name
    cut.write_bytes(storage.read_bytes()[:keep])
    return cut if as_file else target


@SETTINGS
@given(data=st.data(), as_file=st.booleans())
def test_a_truncated_bag_is_refused(good, data, as_file):
    with workdir(good) as work:
        bag = data.draw(truncated_bag(good['setpoint_bag'], work, as_file))
        for argv in setpoint_commands(bag, work, good):
            refused(argv, work)
        shutil.rmtree(work / 'cut_bag')
        bag = data.draw(truncated_bag(good['log_bag'], work, as_file))
        for argv in log_commands(bag, work):
            refused(argv, work)


@pytest.mark.parametrize('argv, problem', [
    (['analyze', 'log_bag', '-o', 'out.csv'], "no topic 'setpoint/point'"),
    (['analyze', 'log_bag', '-o', 'out.csv', '--topic', 'joint_states'], 'has type'),
    (['identify', 'setpoint_bag', '-o', 'out'], "no topic 'joint_states'"),
    (['identify', 'log_bag', '-o', 'out', '--topic', 'sim/platform_pose'], 'has type'),
    (['identify', 'log_bag', '-o', 'out', '--joint-names', 'a', 'b', 'c', 'd'], "no joint 'a'"),
    (['size', 'setpoints', '-o', 'out', '--topic', 'setpoint/point'], 'applies to a bag'),
])
def test_a_bag_of_the_wrong_kind_is_refused(good, tmp_path, argv, problem):
    argv = [good[a] if a in good else tmp_path / a if a.startswith('out') else a for a in argv]
    assert problem in refused(argv, tmp_path)


# --- broken option values ------------------------------------------------------------------


def base_arguments(good, work):
    """Return a good command line of each subcommand (an option given again: the last)."""
    sp, log = good['setpoints'], good['log']
    return {
        'analyze': [sp, '-o', work / 'out.csv'],
        'example': ['-o', work / 'example'],
        'size': [sp, '-o', work / 'sizing'],
        'workspace': ['-o', work / 'ws'],
        'trajectory': ['--start', '0.42', '0', '0', '0', '--end', '0.44', '0', '0', '5',
                       '--duration', '1', '-o', work / 'out.csv'],
        'singularity-map': ['-o', work / 'map.png', '--z', '0.45', '--yaw', '0'],
        'simulate': [sp, '-o', work / 'out.csv'],
        'excite': ['-o', work / 'motion.csv'],
        'identify': [log, '-o', work / 'identified'],
        'place': [sp, '-o', work / 'placed'],
        'design': [sp, '-o', work / 'design', '--space', SPACE, '--budget', '10',
                   '--workers', '1'],
    }


def typed_options():
    """(subcommand, option, nargs, type) of every option whose value has a type."""
    found = []
    for name, command in build_parser().subcommands.items():
        for action in command.options:
            if action.type is not None and action.option_strings:
                found.append((name, action.option_strings[-1], action.nargs or 1, action.type))
    return sorted(found, key=lambda item: item[:2])


def bad_values(kind):
    """Values outside an option type's declared range (``bounds`` or ``integers``)."""
    from upspru_dynamics.core.checks import MAX_MAGNITUDE
    junk = st.one_of(NON_FINITE, st.sampled_from(['1e308', '-1e308', '', ' ', '1,5', '0x10']),
                     NON_NUMERIC)
    if hasattr(kind, 'integers'):
        low, high = kind.integers
        outside = st.integers(max_value=low - 1)
        if high is not None:
            outside = st.one_of(outside, st.integers(min_value=high + 1))
        return st.one_of(outside.map(str), st.sampled_from(['1.5', '2e3', '1e308']), junk)
    low, high, open_low, open_high = kind.bounds
    low = -MAX_MAGNITUDE if low is None else low
    high = MAX_MAGNITUDE if high is None else high

    def outside(v):
        return not ((low < v if open_low else low <= v) and (v < high if open_high else v <= high))
    return st.one_of(st.floats().filter(outside).map(repr), junk)


def test_every_typed_option_declares_its_range():
    """An option read with a bare ``float``/``int`` would take nan, inf or 1e308."""
    for name, option, _, kind in typed_options():
        assert hasattr(kind, 'bounds') or hasattr(kind, 'integers'), (name, option)


@SETTINGS
@given(data=st.data())
def test_a_bad_option_value_is_a_usage_error_naming_it(good, data):
    name, option, nargs, kind = data.draw(st.sampled_from(typed_options()))
    bad = data.draw(bad_values(kind))
    with workdir(good) as work:
        values = ['0.4', '0', '0', '0'][:nargs - 1] + [bad]
        refused([name, *base_arguments(good, work)[name], option, *values], work, usage=option)


def _rows_outside():
    """(duration, rate) in their options' ranges whose samples are not 2..MAX_SAMPLES."""
    from upspru_dynamics.core.trajectory import MAX_SAMPLES
    many = st.tuples(st.floats(1.0, 1e6), st.floats(1.0, 1e6)).filter(
        lambda p: p[0] * p[1] > MAX_SAMPLES)
    few = st.tuples(st.floats(1.0, 1e6), st.floats(1e-9, 1.0)).filter(
        lambda p: p[0] * p[1] < 0.5)
    return st.one_of(many, few)


@SETTINGS
@given(pair=_rows_outside(), command=st.sampled_from(['trajectory', 'excite']))
def test_duration_times_rate_is_bounded_naming_both_options(good, pair, command):
    duration, rate = pair
    with workdir(good) as work:
        line = refused([command, *base_arguments(good, work)[command], '--duration',
                        repr(duration), '--rate', repr(rate)], work)
        assert '--duration x --rate' in line, line


def test_every_subcommand_is_covered(good, tmp_path):
    """Each subcommand has a good command line here, and each that reads a robot YAML is run."""
    commands = build_parser().subcommands
    assert set(commands) == set(base_arguments(good, tmp_path))
    with_config = {name for name, command in commands.items()
                   if any('--config' in a.option_strings for a in command.options)}
    assert with_config == {argv[0] for argv in config_commands('x', tmp_path, good)}


# --- the reported cases, one by one ------------------------------------------------------


@pytest.mark.parametrize('last_t, problem', [
    ('1e308', "line 22, column 't': t = 1e+308 s is beyond"),
    ('1000', "line 22, column 't': t = 1000.0 is 999.981 s after the previous t = 0.019 (line "
     '21): 999,981 times the median step 0.001 s'),
])
def test_a_mistyped_last_t_is_refused_at_its_line(good, tmp_path, last_t, problem):
    header, rows = good['setpoint_table']
    rows = [list(r) for r in rows]
    rows[-1][0] = last_t
    path = _write_table(tmp_path / 'sp.csv', header, rows)
    for argv in setpoint_commands(path, tmp_path, good):
        assert problem in refused(argv, tmp_path)


@pytest.mark.parametrize('argv, option', [
    (['trajectory', '--duration', '1e308'], '--duration'),
    (['trajectory', '--rate', '1e308'], '--rate'),
    (['excite', '--duration', '1e308'], '--duration'),
    (['excite', '--rate', 'nan'], '--rate'),
    (['simulate', '--kp', '1e308'], '--kp'),
    (['singularity-map', '--yaw', 'inf'], '--yaw'),
])
def test_an_absurd_option_value_is_a_usage_error(good, tmp_path, argv, option):
    name, *rest = argv
    refused([name, *base_arguments(good, tmp_path)[name], *rest], tmp_path, usage=option)


def test_messages_show_numbers_not_numpy_reprs():
    """Errors of the core that get numpy values print them as numbers."""
    import numpy as np
    from upspru_dynamics.core.geometry import rotation_matrix
    from upspru_dynamics.core.payload import Payload
    from upspru_dynamics.core.simulation import ServoLoop
    model = RobotModel.default()
    problems = []
    for call in (lambda: Payload.of(np.float64(np.nan)),
                 lambda: Payload.of(1.0, np.array([0.0, np.inf, 0.0])),
                 lambda: rotation_matrix(np.zeros(4)),
                 lambda: model.forward_kinematics([0.42] * 4, guess=np.array([0.0, 0, 0, 0]))):
        with pytest.raises(ValueError) as info:
            call()
        problems.append(str(info.value))
    problems.append(ServoLoop.check(ServoLoop.__new__(ServoLoop), np.float64(np.nan),
                                    [0.0] * 4, [0.0] * 4, [0.0] * 4))
    for text in problems:
        assert 'nan' in text or 'inf' in text or '0.0' in text, text
        assert not FORBIDDEN.search(text), text
