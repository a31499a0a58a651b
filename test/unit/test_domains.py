"""
The registry of test domains (``devkit.domains``): distinct, in range, and used by name.

Every module under test/ros and bench that starts DDS processes names its
domain (``DOMAIN = 'name'``, a dict of names, a ``--domain`` default, a name
passed to the harness); each name must be registered, and no two modules
name the same one. No module of test/, bench/ or devkit/ spells a domain as
a number (``domain = 39``, ``harness.domain(39)``, ``domain_id=39``,
``ROS_DOMAIN_ID='39'``). The integrators' example
(test_integration_example.py, shown in doc/testing.md) keeps a plain
number, which must be the registry's.

Everything is read from the source with ``ast``; where a domain goes is
known from the names of the parameters that take one (``domain``,
``domain_id``) in devkit/, bench/, upspru_dynamics/testing/ and the module.
"""

import ast
from pathlib import Path

from devkit import domains
import pytest

REPO = Path(__file__).resolve().parents[2]
#: The modules that may start DDS processes.
MODULES = sorted([*(REPO / 'test' / 'ros').glob('*.py'), *(REPO / 'bench').glob('*.py')])
#: The registry itself, and the integrators' example with its documented plain number.
REGISTRY_FILE = REPO / 'devkit' / 'domains.py'
EXAMPLE = REPO / 'test' / 'ros' / 'test_integration_example.py'
#: Every module that must not spell a domain as a number.
SCANNED = sorted(path for folder in ('test', 'bench', 'devkit')
                 for path in (REPO / folder).rglob('*.py') if path not in (REGISTRY_FILE, EXAMPLE))
#: Where functions that take a domain are defined (besides the calling module itself).
LIBRARIES = sorted([*(REPO / 'devkit').glob('*.py'), *(REPO / 'bench').glob('*.py'),
                    REPO / 'upspru_dynamics' / 'testing' / '__init__.py'])
#: Parameters that take a domain (a number or a registered name).
DOMAIN_PARAMETERS = ('domain', 'domain_id')
ENV = 'ROS_DOMAIN_ID'
FUNCTIONS = (ast.FunctionDef, ast.AsyncFunctionDef)


def parse(path):
    return ast.parse(path.read_text(), str(path))


def rel(path):
    """Return ``path`` relative to the repository where it is in it."""
    return path.relative_to(REPO) if path.is_relative_to(REPO) else path


def is_domain(name):
    """Return whether a variable, attribute or option called ``name`` holds a domain."""
    return name.lower().lstrip('-').endswith(('domain', 'domains', 'domain_id'))


def called_name(call):
    """Return the last name of what ``call`` calls (``a.b.f(...)``: 'f'), or None."""
    func = call.func
    return func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', None)


def text(node):
    """Return the string constant ``node`` is, or None."""
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def number(node):
    """Return the number a literal spells (39, '39', str(39), 39 + offset), or None."""
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    if text(node) is not None and text(node).isdigit():
        return int(node.value)
    if isinstance(node, ast.Call) and called_name(node) in ('str', 'int') and node.args:
        return number(node.args[0])
    if isinstance(node, ast.BinOp):
        left = number(node.left)
        return left if left is not None else number(node.right)
    return None


def domain_positions(*paths):
    """
    Map each function or class name -> positions of its domain parameters (none: empty).

    A method's positions do not count ``self``; a class's are its ``__init__``'s.
    """
    found = {}
    for path in paths:
        for owner in ast.walk(parse(path)):
            if not isinstance(owner, (ast.Module, ast.ClassDef) + FUNCTIONS):
                continue
            for node in owner.body:
                if not isinstance(node, FUNCTIONS):
                    continue
                names = [a.arg for a in node.args.posonlyargs + node.args.args]
                method = isinstance(owner, ast.ClassDef)
                name = owner.name if method and node.name == '__init__' else node.name
                found.setdefault(name, set()).update(
                    i - method for i, arg in enumerate(names) if arg in DOMAIN_PARAMETERS)
    return found


LIBRARY_POSITIONS = {name: at for name, at in domain_positions(*LIBRARIES).items() if at}


def domain_arguments(tree, own):
    """
    Yield (line, node) of every expression given where a domain goes in ``tree``.

    A domain goes into an assignment to a domain variable or attribute (tuples
    paired, a dict's values), a parameter's default, a ``domain``/``domain_id``
    argument (by keyword or position), a ``--domain`` option's default, a
    ``pytest.mark.parametrize`` column named domain, and ``ROS_DOMAIN_ID``.
    """
    for node in ast.walk(tree):
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in getattr(node, 'targets', [getattr(node, 'target', None)]):
                yield from assigned(target, node.value)
        elif isinstance(node, FUNCTIONS + (ast.Lambda,)):
            args = node.args.posonlyargs + node.args.args
            pairs = [*zip(args[len(args) - len(node.args.defaults):], node.args.defaults),
                     *zip(node.args.kwonlyargs, node.args.kw_defaults)]
            yield from ((d.lineno, d) for a, d in pairs if d and a.arg in DOMAIN_PARAMETERS)
        elif isinstance(node, ast.Call):
            yield from called(node, own)
        elif isinstance(node, ast.Dict):
            yield from ((v.lineno, v) for k, v in zip(node.keys, node.values)
                        if k is not None and text(k) == ENV)


def assigned(target, value):
    """Yield (line, node) of the values ``target = value`` gives to domain names."""
    if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple):
        for name, item in zip(target.elts, value.elts):
            yield from assigned(name, item)
        return
    if isinstance(target, ast.Subscript) and text(target.slice) == ENV:
        yield value.lineno, value
    name = getattr(target, 'id', getattr(target, 'attr', ''))
    if value is not None and is_domain(name):
        values = value.values if isinstance(value, ast.Dict) else [value]
        yield from ((item.lineno, item) for item in values)


def called(call, own):
    """
    Yield (line, node) of the arguments of ``call`` that are domains.

    ``f(...)`` is the module's own ``f`` where it defines one (``own``), else a
    library's; ``x.f(...)`` a library's where one defines it.
    """
    name = called_name(call)
    first, second = (own, LIBRARY_POSITIONS) if isinstance(call.func, ast.Name) else \
        (LIBRARY_POSITIONS, own)
    positions = first[name] if name in first else second.get(name, ())
    yield from ((k.value.lineno, k.value) for k in call.keywords
                if k.arg in DOMAIN_PARAMETERS + (ENV,))
    yield from ((call.args[i].lineno, call.args[i])
                for i in positions if i < len(call.args))
    if name == 'add_argument' and any(is_domain(text(a) or '') for a in call.args):
        yield from ((k.value.lineno, k.value) for k in call.keywords if k.arg == 'default')
    if len(call.args) >= 2 and text(call.args[0]) == ENV:          # setenv, setdefault
        yield call.args[1].lineno, call.args[1]
    if name == 'parametrize' and call.args and text(call.args[0]) and \
            isinstance(call.args[1], (ast.List, ast.Tuple)):
        columns = [c.strip() for c in text(call.args[0]).split(',')]
        for column in [i for i, c in enumerate(columns) if is_domain(c)]:
            rows = [row.elts[column] if len(columns) > 1 else row for row in call.args[1].elts]
            yield from ((row.lineno, row) for row in rows)


def domains_given(path):
    """Return (line, node) of every domain given in module ``path``."""
    tree = parse(path)
    return sorted(set(domain_arguments(tree, domain_positions(path))), key=lambda item: item[0])


def domain_names(path):
    """Return the domain names (string literals) module ``path`` gives, module-wide."""
    return [text(node) for _, node in domains_given(path)
            if text(node) is not None and not text(node).isdigit()]


def numbered_domains(path):
    """Return a message for each domain module ``path`` gives as a number."""
    return [f'{rel(path)}:{line}: domain {number(node)} is a number ({ast.unparse(node)}); '
            'register a name in devkit/domains.py and give the name'
            for line, node in domains_given(path) if number(node) is not None]


def imported_names(tree):
    """Return every name an import in ``tree`` binds."""
    return {alias.asname or alias.name.split('.')[0] for node in ast.walk(tree)
            if isinstance(node, (ast.Import, ast.ImportFrom)) for alias in node.names}


def starts_dds(path):
    """Return whether module ``path`` hands a domain to the harness, to rclpy or to the env."""
    for node in ast.walk(parse(path)):
        if text(node) == ENV or isinstance(node, ast.Call) and (
                called_name(node) in LIBRARY_POSITIONS
                or any(k.arg in DOMAIN_PARAMETERS + (ENV,) for k in node.keywords)):
            return True
    return False


def borrowed_domains(path):
    """Return a message for each domain module ``path`` takes from another module's variable."""
    modules = imported_names(parse(path))
    return [f"{rel(path)}:{line}: domain {ast.unparse(node)} is another module's; "
            'register a name of its own in devkit/domains.py'
            for line, node in domains_given(path)
            if isinstance(node, ast.Attribute) and is_domain(node.attr)
            and isinstance(node.value, ast.Name) and node.value.id in modules]


# ----------------------------------------------------------------------------- tests
def test_numbers_are_distinct_and_in_fast_dds_range():
    """No two registered names share a number; every number is within Fast DDS's range."""
    numbers = list(domains.REGISTRY.values())
    assert len(set(numbers)) == len(numbers), 'two names share a domain'
    assert all(isinstance(n, int) and 0 <= n <= domains.MAX_DOMAIN for n in numbers)


@pytest.mark.parametrize('path', MODULES, ids=lambda p: f'{p.parent.name}/{p.name}')
def test_every_named_domain_is_registered(path):
    """Every domain name a test/ros or bench module gives is in the registry."""
    for name in domain_names(path):
        assert name in domains.REGISTRY, f'{rel(path)}: domain {name!r} is not registered'


@pytest.mark.parametrize('path', SCANNED, ids=lambda p: str(rel(p)))
def test_no_domain_is_given_as_a_number(path):
    """No module of test/, bench/, devkit/ gives a domain as a literal number."""
    problems = numbered_domains(path)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('path', [p for p in MODULES if starts_dds(p) and p != EXAMPLE],
                         ids=lambda p: f'{p.parent.name}/{p.name}')
def test_every_dds_module_names_a_domain_of_its_own(path):
    """A module starting DDS processes names a registered domain, and borrows none."""
    problems = borrowed_domains(path)
    if not domain_names(path):
        problems.append(f'{rel(path)}: starts DDS processes but names no registered domain')
    assert not problems, '\n'.join(problems)


def test_no_two_modules_name_the_same_domain():
    """Each registered name is given by one module only (no two share a domain by accident)."""
    owners = {}
    for path in MODULES:
        for name in set(domain_names(path)):
            owners.setdefault(name, []).append(str(rel(path)))
    shared = {name: paths for name, paths in owners.items() if len(paths) > 1}
    assert not shared, shared


def test_the_modules_name_most_of_the_registry():
    """The walk sees the modules' names: most of the registry is named by some module."""
    used = {name for path in MODULES for name in domain_names(path)}
    assert len(used) >= 30, sorted(used)


def test_the_integrators_example_uses_its_registered_number():
    """The integrators' example's plain number is the registry's."""
    assert f"DOMAIN = {domains.of('integration_example')} + int(" in EXAMPLE.read_text()


def test_an_unknown_name_is_refused_naming_the_known_ones():
    """domains.of of an unknown name raises a KeyError listing the known names."""
    with pytest.raises(KeyError, match='no test domain registered as .*plant_node'):
        domains.of('no_such_module')


@pytest.mark.parametrize('given', [17, '17'], ids=['number', 'digits'])
def test_a_number_or_its_digits_is_a_domain_id(monkeypatch, given):
    """harness.domain shifts a number, its digits or a registered name by the offset."""
    from devkit import harness
    monkeypatch.setenv('UPSPRU_TEST_DOMAIN_OFFSET', '3')
    assert harness.domain(given) == 20
    assert harness.domain('bench_node') == domains.of('bench_node') + 3


# ----------------------------------------------------------------------------- the checks fail
PLANTED = """
import argparse
import os

from bench import bench_node
from devkit import harness
import rclpy


def start(prefix, name, domain=40, ns='/x'):
    domain = 39
    harness.ros_env(41, prefix)
    harness.Peer(bench_node.DOMAIN, ns)
    rclpy.init(domain_id=harness.domain(42))
    start(prefix, 'dynamics_node', 43, ns)
    os.environ['ROS_DOMAIN_ID'] = '44'
    env = dict(os.environ, ROS_DOMAIN_ID=str(45))
    monkeypatch.setenv('ROS_DOMAIN_ID', '46')
    argparse.ArgumentParser().add_argument('--domain', type=int, default=47)
    harness.serving(prefix, domain, ns)
"""


def test_planted_numbers_and_a_borrowed_domain_are_seen(tmp_path):
    """Every way of giving a domain as a number is reported; bench_node.DOMAIN is borrowed."""
    path = tmp_path / 'planted.py'
    path.write_text(PLANTED)
    assert sorted(int(m.split(': domain ')[1].split()[0]) for m in numbered_domains(path)) == \
        list(range(39, 48))
    with pytest.raises(AssertionError, match=r'(?s)planted.py:13: domain bench_node.DOMAIN is '
                                             r"another module's.*names no registered domain"):
        test_every_dds_module_names_a_domain_of_its_own(path)


def test_planted_modules_sharing_a_name_are_refused(tmp_path, monkeypatch):
    """Two modules naming the same registered domain fail, both named."""
    paths = [tmp_path / 'first.py', tmp_path / 'second.py']
    for path in paths:
        path.write_text("from devkit import harness\nDOMAIN = 'plant_node'\n"
                        'harness.ros_env(DOMAIN)\n')
    monkeypatch.setitem(globals(), 'MODULES', paths)
    with pytest.raises(AssertionError, match=r"'plant_node': \[.*first.py', .*second.py'\]"):
        test_no_two_modules_name_the_same_domain()
