"""
The layers are folders, and imports only run down them (doc/architecture.md).

The import graph is read from the source with ``ast``: every import (also
the ones inside functions), and every ``importlib.import_module``,
``__import__`` or ``importlib.util.find_spec`` of a literal module name (or
of a module-level string constant). The test needs neither ROS nor the
modules' own imports to work.

Besides the two packages, the checkout's folders devkit/, bench/ and test/
are read: for the outer rules (who may import whom) and for private names:
no module reads another module's private names, and no module reads an
object's private attribute (``obj._x``, ``getattr(obj, '_x')``) unless
``obj`` is ``self``, ``cls``, ``super()`` or a class of the module itself
(``FOREIGN_PRIVATES``: the few library internals we must read, each with
its reason).
"""

import ast
import functools
from pathlib import Path
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ('upspru_dynamics', 'msg_adapters')
#: Every folder read: the two packages, then the checkout's harness, benchmarks and tests.
ROOTS = PACKAGES + ('devkit', 'bench', 'test')
#: Folder -> the folders it must not import (test/ may import all of them).
FORBIDDEN = {
    'upspru_dynamics': {'devkit', 'bench', 'test'},
    'msg_adapters': {'devkit', 'bench', 'test'},
    'devkit': {'bench', 'test'},
    'bench': {'test'},
    'test': set(),
}

#: Layer of each folder, lowest first; a module may import its own layer and those below.
RANK = {
    'upspru_dynamics.core': 0,
    'upspru_dynamics': 0,                  # the package's top: re-exports the core
    'upspru_dynamics.logic': 1,
    'msg_adapters': 2,
    'upspru_dynamics.analysis': 3,         # no rclpy: never imports a node
    'upspru_dynamics.nodes': 4,            # may use the analysis readers (a bag to play)
    'upspru_dynamics.testing': 5,
    'upspru_dynamics.__main__': 5,
}
#: Third-party top-level modules a ROS-free layer may import (what it uses today); besides
#: them only the standard library and our own modules (by RANK). Other layers: unchecked.
THIRD_PARTY = {
    'upspru_dynamics.core': {'numpy', 'yaml'},
    'upspru_dynamics': set(),
    'upspru_dynamics.logic': {'numpy'},
    'upspru_dynamics.analysis': {'dask', 'distributed', 'matplotlib', 'numpy', 'pymoo',
                                 'rosbags', 'scipy', 'yaml'},
}
#: Core modules that may import scipy too (on first use): the estimation's zero-phase filter
#: and the consistency projection. The dynamics itself stays numpy only.
CORE_SCIPY = {'upspru_dynamics.core.signals', 'upspru_dynamics.core.consistency'}
#: Calls that import (or look up, as a guard) the module named by their first argument.
DYNAMIC_IMPORTS = {'import_module', '__import__', 'find_spec'}
#: Calls that read or write the attribute named by their second argument.
ATTRIBUTE_CALLS = {'getattr', 'setattr', 'delattr', 'hasattr'}
#: Nodes that open a scope of their own names.
SCOPES = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)
#: The receivers whose private attributes a module may read: its own instance and class.
OWN = ('self', 'cls')
#: (module, 'receiver._attribute') -> why: library internals read for want of a public API.
FOREIGN_PRIVATES = {
    ('upspru_dynamics.nodes.node_parameters', 'node._parameter_overrides'):
        'rclpy 7.1.6 offers no public view of the overrides given but not declared (refused)',
}


def module_name(path, repo=REPO):
    """Return the dotted name of the file ``path`` (a package: its folder's)."""
    parts = list(path.relative_to(repo).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def find_modules(repo=REPO):
    """Map module name -> (path, is_package) for every module under ROOTS."""
    found = {}
    for root in ROOTS:
        for path in sorted((repo / root).rglob('*.py')):
            found[module_name(path, repo)] = (path, path.name == '__init__.py')
    return found


MODULES = find_modules()
#: Bare name -> module of each test module (pytest imports them by their file's stem).
TEST_STEMS = {name.split('.')[-1]: name for name in MODULES if name.startswith('test.')}


def is_private(name):
    """Return whether ``name`` is private: one leading underscore, not a dunder."""
    return name.startswith('_') and not (name.startswith('__') and name.endswith('__'))


@functools.lru_cache(maxsize=None)
def parse(path):
    return ast.parse(path.read_text(), str(path))


def absolute(importer, dotted, level):
    """Return ``dotted`` (relative by ``level`` dots) as an absolute name, from ``importer``."""
    if not level:
        return dotted
    path, is_package = MODULES[importer]
    base = importer.split('.') if is_package else importer.split('.')[:-1]
    return '.'.join(base[:len(base) - level + 1] + ([dotted] if dotted else []))


def full_name(dotted, importer):
    """
    Return ``dotted`` with a bare test module name made full (``test_bags``: test.unit.test_bags).

    Test modules are imported by their bare name (pytest puts their folder on
    sys.path); a sibling of the importer first, ``conftest`` is test/conftest.py.
    """
    top, _, rest = dotted.partition('.')
    if top not in TEST_STEMS:
        return dotted
    sibling = importer.rsplit('.', 1)[0] + '.' + top
    module = sibling if sibling in MODULES else TEST_STEMS[top]
    return f'{module}.{rest}' if rest else module


def ours(dotted, importer):
    """Return the module of ours that ``dotted`` names (the longest known prefix), or None."""
    parts = full_name(dotted, importer).split('.')
    if parts[0] not in ROOTS:
        return None
    for end in range(len(parts), 0, -1):
        if '.'.join(parts[:end]) in MODULES:
            return '.'.join(parts[:end])
    return parts[0]                       # a folder without __init__ (test/)


def module_named(dotted, importer):
    """Return our module that ``dotted`` is itself (not a name inside it), or None."""
    full = full_name(dotted, importer)
    return full if full in MODULES else None


def string_constants(tree):
    """Map name -> value of every module-level ``NAME = 'text'``."""
    return {node.targets[0].id: node.value.value for node in tree.body
            if isinstance(node, ast.Assign) and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name) and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)}


def called_name(call):
    """Return the last name of what ``call`` calls (``a.b.f(...)``: 'f'), or None."""
    func = call.func
    return func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', None)


def dynamic_import(call, constants):
    """Return the module a dynamic import ``call`` names: '' if unreadable, None if no import."""
    if called_name(call) not in DYNAMIC_IMPORTS or not call.args:
        return None
    arg = call.args[0]
    if isinstance(arg, ast.Name) and arg.id in constants:
        return constants[arg.id]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    return ''


def imports_of(name):
    """
    Return (module, line) of every import in ``name``; ours resolved, others as written.

    A dynamic import whose module cannot be read from the source gives module None.
    """
    path, _ = MODULES[name]
    tree = parse(path)
    constants = string_constants(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = absolute(name, node.module or '', node.level)
            for alias in node.names:          # 'from pkg import module' names a module
                found.append((ours(f'{target}.{alias.name}', name) or target, node.lineno))
        elif isinstance(node, ast.Call):
            literal = dynamic_import(node, constants)
            if literal:
                dots = len(literal) - len(literal.lstrip('.'))
                found.append((absolute(name, literal[dots:], dots), node.lineno))
            elif literal == '':
                found.append((None, node.lineno))
    return [(target and (ours(target, name) or target), line) for target, line in found]


def layer(name):
    """Return the RANK key owning module ``name`` (longest prefix), None outside the packages."""
    owners = [key for key in RANK if name == key or name.startswith(key + '.')]
    return max(owners, key=len) if owners else None


def where(name, line):
    """Return 'file:line' of module ``name``, the file relative to the repository."""
    path = MODULES[name][0]
    return f'{path.relative_to(REPO) if path.is_relative_to(REPO) else path}:{line}'


IMPORTS = {name: imports_of(name) for name in MODULES}
GRAPH = {name: [(t, line) for t, line in IMPORTS[name] if t in MODULES] for name in MODULES}
PACKAGE_MODULES = sorted(name for name in MODULES if layer(name))


# ----------------------------------------------------------------------------- private names
def bindings(scope, importer):
    """
    Map each name ``scope`` binds itself -> the module of ours it is, or None (not a module).

    Nested scopes are not entered. A name is a module only if every binding of
    it in the scope is an import of one of our modules.
    """
    found = {}

    def bind(name, module):
        found[name] = module if found.get(name, module) == module else None

    def visit(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                for alias in child.names:
                    dotted = alias.name if alias.asname else alias.name.split('.')[0]
                    bind(alias.asname or dotted, module_named(dotted, importer))
            elif isinstance(child, ast.ImportFrom):
                target = absolute(importer, child.module or '', child.level)
                for alias in child.names:
                    bind(alias.asname or alias.name,
                         module_named(f'{target}.{alias.name}', importer))
            elif isinstance(child, ast.Name) and not isinstance(child.ctx, ast.Load):
                bind(child.id, None)
            elif isinstance(child, ast.arg):
                bind(child.arg, None)
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                bind(child.name, None)
            elif isinstance(child, ast.ExceptHandler) and child.name:
                bind(child.name, None)
            if not isinstance(child, SCOPES):
                visit(child)

    if isinstance(scope, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
        for argument in ast.walk(scope.args):
            if isinstance(argument, ast.arg):
                bind(argument.arg, None)
    visit(scope)
    return found


def module_of(node, env):
    """Return the module of ours the expression ``node`` (``a`` or ``a.b.c``) is, or None."""
    attrs = []
    while isinstance(node, ast.Attribute):
        attrs.insert(0, node.attr)
        node = node.value
    if not isinstance(node, ast.Name) or not env.get(node.id):
        return None
    dotted = '.'.join([env[node.id]] + attrs)
    return dotted if dotted in MODULES else None


def private_reads(node, env, importer):
    """Yield (line, module, name) of each use of another module's private name below ``node``."""
    for child in ast.iter_child_nodes(node):
        inner = {**env, **bindings(child, importer)} if isinstance(child, SCOPES) else env
        module, name = None, None
        if isinstance(child, ast.Attribute) and is_private(child.attr):
            module, name = module_of(child.value, env), child.attr
        elif isinstance(child, ast.ImportFrom):
            target = absolute(importer, child.module or '', child.level)
            names = [a.name for a in child.names if is_private(a.name)]
            module, name = ours(target, importer), ', '.join(names) or None
        elif (isinstance(child, ast.Call) and called_name(child) in ATTRIBUTE_CALLS
              and len(child.args) >= 2 and isinstance(child.args[1], ast.Constant)
              and isinstance(child.args[1].value, str) and is_private(child.args[1].value)):
            module, name = module_of(child.args[0], env), child.args[1].value
        if module and name and not may_read_privates(importer, module):
            yield child.lineno, module, name
        yield from private_reads(child, inner, importer)


def owned(receiver, classes):
    """Tell whether ``receiver`` (an expression) is self, cls, super() or one of ``classes``."""
    if isinstance(receiver, ast.Name):
        return receiver.id in OWN or receiver.id in classes
    return (isinstance(receiver, ast.Call) and isinstance(receiver.func, ast.Name)
            and receiver.func.id == 'super' and not receiver.args)


def attribute_reads(node, env, classes, importer):
    """Yield (line, 'receiver._name') of each private attribute read on another's object."""
    for child in ast.iter_child_nodes(node):
        inner = {**env, **bindings(child, importer)} if isinstance(child, SCOPES) else env
        receiver, name = None, None
        if isinstance(child, ast.Attribute) and is_private(child.attr):
            receiver, name = child.value, child.attr
        elif (isinstance(child, ast.Call) and called_name(child) in ATTRIBUTE_CALLS
              and len(child.args) >= 2 and isinstance(child.args[1], ast.Constant)
              and isinstance(child.args[1].value, str) and is_private(child.args[1].value)):
            receiver, name = child.args[0], child.args[1].value
        if (receiver is not None and module_of(receiver, env) is None
                and not owned(receiver, classes)):
            yield child.lineno, f'{ast.unparse(receiver)}.{name}'
        yield from attribute_reads(child, inner, classes, importer)


def private_attribute_uses(name):
    """Return (line, 'receiver._name') of each private attribute read of an object not ours."""
    tree = parse(MODULES[name][0])
    classes = {node.name for node in ast.walk(tree) if isinstance(node, ast.ClassDef)}
    return sorted({(line, what) for line, what in
                   attribute_reads(tree, bindings(tree, name), classes, name)
                   if (name, what) not in FOREIGN_PRIVATES})


def may_read_privates(reader, module):
    """Return whether ``reader`` may use ``module``'s privates: itself, or its package's top."""
    return reader == module or (MODULES[reader][1] and module.startswith(reader + '.'))


def private_uses(name):
    """Return (line, module, private name) of each use of another module's private name."""
    tree = parse(MODULES[name][0])
    return sorted(set(private_reads(tree, bindings(tree, name), name)))


# ----------------------------------------------------------------------------- tests
def test_the_walk_sees_every_layer_and_folder():
    """The walk finds every layer of RANK and every folder of ROOTS."""
    assert {layer(name) for name in PACKAGE_MODULES} == set(RANK)
    assert {name.split('.')[0] for name in MODULES} == set(ROOTS)
    assert len(PACKAGE_MODULES) > 40 and len(MODULES) > 120


def upward_imports(name):
    """Return a message for each import of package module ``name`` not of its layer or below."""
    mine = layer(name)
    return [f'{where(name, line)}: {name} imports {target} ({theirs} is not below {mine})'
            for target, line in GRAPH[name] for theirs in [layer(target)]
            if theirs and RANK[theirs] > RANK[mine]]


def unreadable_imports(name):
    """Return a message for each dynamic import in ``name`` whose module the source hides."""
    return [f'{where(name, line)}: a dynamic import whose module the source does not name'
            for target, line in IMPORTS[name] if target is None]


def forbidden_imports(name):
    """Return a message for each import by ``name`` of a folder its own folder must not import."""
    mine = name.split('.')[0]
    return [f'{where(name, line)}: {name} imports {target} ({mine}/ must not import {theirs}/)'
            for target, line in IMPORTS[name] for theirs in [target and target.split('.')[0]]
            if theirs in FORBIDDEN[mine]]


def foreign_imports(name):
    """Return a message for each import by ``name`` outside its layer's allowlist."""
    allowed = THIRD_PARTY[layer(name)] | ({'scipy'} if name in CORE_SCIPY else set())
    return [f'{where(name, line)}: {name} imports {target}; {layer(name)} may import only the '
            f'standard library, our own modules and {sorted(allowed)}'
            for target, line in IMPORTS[name] if target is not None
            for top in [target.split('.')[0]]
            if not (top in sys.stdlib_module_names or top in ROOTS or top in allowed)]


@pytest.mark.parametrize('name', PACKAGE_MODULES)
def test_imports_run_only_downward(name):
    """Each import of a package module (static or dynamic) is of its own layer or one below."""
    problems = upward_imports(name)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('name', PACKAGE_MODULES)
def test_every_dynamic_import_names_its_module(name):
    """A package's import_module/__import__/find_spec names a literal module (or a constant)."""
    problems = unreadable_imports(name)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('name', sorted(MODULES))
def test_outer_folders_import_only_what_they_may(name):
    """Packages import no devkit/bench/test; devkit no bench/test; bench no test."""
    problems = forbidden_imports(name)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('name', sorted(n for n in PACKAGE_MODULES if layer(n) in THIRD_PARTY))
def test_ros_free_layers_import_only_their_allowlist(name):
    """core, logic and analysis import the standard library, us, and their THIRD_PARTY only."""
    problems = foreign_imports(name)
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('name', sorted(MODULES))
def test_no_module_reads_another_modules_private_names(name):
    """No ``from ours import _x``, ``alias._x`` or ``getattr(alias, '_x')`` on a module of ours."""
    problems = [f'{where(name, line)}: {name} uses {module}.{private}'
                for line, module, private in private_uses(name)]
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('name', sorted(MODULES))
def test_no_module_reads_another_objects_private_attributes(name):
    """No ``obj._x`` (or ``getattr(obj, '_x')``) unless obj is self, cls, super() or our class."""
    problems = [f'{where(name, line)}: {name} reads {what} (a private attribute of an object '
                'not its own: give it a public name)'
                for line, what in private_attribute_uses(name)]
    assert not problems, '\n'.join(problems)


def test_the_foreign_privates_allowed_are_all_still_read():
    """Each FOREIGN_PRIVATES entry is read where it says (no stale allowance)."""
    for module, what in FOREIGN_PRIVATES:
        tree = parse(MODULES[module][0])
        reads = attribute_reads(tree, bindings(tree, module), set(), module)
        assert what in {w for _, w in reads}, \
            (module, what)


def test_there_is_no_circle():
    """The import graph of every module read has no circle."""
    state = {}

    def visit(name, trail):
        state[name] = 'open'
        for target, line in GRAPH[name]:
            if state.get(target) == 'open':
                circle = trail[trail.index(target):] + [target] if target in trail else \
                    [name, target]
                pytest.fail('import circle: ' + ' -> '.join(circle) + f' ({name}:{line})')
            if target not in state:
                visit(target, trail + [target])
        state[name] = 'done'

    for name in sorted(MODULES):
        if name not in state:
            visit(name, [name])


# ----------------------------------------------------------------------------- the checks fail
def test_a_planted_upward_import_and_circle_are_seen(monkeypatch):
    """A planted circle and a planted upward import each fail their test."""
    monkeypatch.setitem(GRAPH, 'upspru_dynamics.core.state',
                        GRAPH['upspru_dynamics.core.state'] + [('upspru_dynamics.core.model', 1)])
    with pytest.raises(pytest.fail.Exception, match='import circle'):
        test_there_is_no_circle()
    monkeypatch.setitem(GRAPH, 'upspru_dynamics.core.model',
                        GRAPH['upspru_dynamics.core.model']
                        + [('upspru_dynamics.logic.watchdog', 1)])
    with pytest.raises(AssertionError, match='is not below'):
        test_imports_run_only_downward('upspru_dynamics.core.model')


PLANTED_CORE = """
import importlib
import importlib.util
import upspru_dynamics.core.model as model_module
from upspru_dynamics.core import model
from upspru_dynamics.core.model import _Constants, RobotModel
import tf2_ros
from . import state
BAGS = 'upspru_dynamics.analysis.bags'


def guarded(name, obj):
    if importlib.util.find_spec(BAGS) is None:
        return __import__('devkit.harness')
    model_module._chunk_rows(3)
    state._parse = getattr(model, '_MAX_CHUNK')
    obj._x, RobotModel._y, model.__file__, model_module.RobotModel.__doc__, self._z
    importlib.import_module('message_filters')
    return importlib.import_module(name)


def shadowed(model):
    return model._chunk_rows


class Own:
    _cache = {}

    def method(self, other, node):
        self._x, Own._cache, super()._y, node.server.state
        return other._x, node._server.serve, getattr(node, '_sync'), (lambda: self._z)()
"""
PLANTED_DEVKIT = """
import bench.bench_node
from test_bags import write_bag


def run():
    import conftest
    import test_bags as bags
    return bench.bench_node._Driver, conftest.ROBOT_YAML, bags._helper
"""


@pytest.fixture
def plant(tmp_path, monkeypatch):
    """Return a function writing ``source`` as module ``name`` (in a scratch folder)."""
    def planted(name, source):
        path = tmp_path / f'{name}.py'
        path.write_text(source)
        monkeypatch.setitem(MODULES, name, (path, False))
        monkeypatch.setitem(IMPORTS, name, imports_of(name))
        monkeypatch.setitem(GRAPH, name, [(t, n) for t, n in IMPORTS[name] if t in MODULES])
        return name
    return planted


def test_planted_dynamic_imports_are_read(plant):
    """Literal (or constant) find_spec/__import__/import_module import; others are refused."""
    name = plant('upspru_dynamics.core.planted', PLANTED_CORE)
    assert [m.split(': ', 1)[1] for m in upward_imports(name)] == [
        f'{name} imports upspru_dynamics.analysis.bags (upspru_dynamics.analysis is not below '
        'upspru_dynamics.core)']
    assert [m.split('.py:')[1] for m in unreadable_imports(name)] == [
        '19: a dynamic import whose module the source does not name']


def test_planted_outer_folder_imports_are_seen(plant):
    """A package importing devkit (dynamically), devkit importing bench and test are refused."""
    core = plant('upspru_dynamics.core.planted', PLANTED_CORE)
    devkit = plant('devkit.planted', PLANTED_DEVKIT)
    assert [m.split('.py:')[1] for m in forbidden_imports(core) + forbidden_imports(devkit)] == [
        f'14: {core} imports devkit.harness (upspru_dynamics/ must not import devkit/)',
        f'2: {devkit} imports bench.bench_node (devkit/ must not import bench/)',
        f'3: {devkit} imports test.unit.test_bags (devkit/ must not import test/)',
        f'7: {devkit} imports test.conftest (devkit/ must not import test/)',
        f'8: {devkit} imports test.unit.test_bags (devkit/ must not import test/)']


def test_planted_foreign_modules_are_named(plant):
    """tf2_ros and a dynamic import of message_filters in core fail, with file and line."""
    name = plant('upspru_dynamics.core.planted', PLANTED_CORE)
    assert [m.split('.py:')[1].split(';')[0] for m in foreign_imports(name)] == [
        f'7: {name} imports tf2_ros', f'18: {name} imports message_filters']


def test_planted_private_reads_are_seen(plant):
    """Every private use of the planted modules is found, none of their object or dunder reads."""
    core = plant('upspru_dynamics.core.planted', PLANTED_CORE)
    devkit = plant('devkit.planted', PLANTED_DEVKIT)
    assert private_uses(core) == [
        (6, 'upspru_dynamics.core.model', '_Constants'),
        (15, 'upspru_dynamics.core.model', '_chunk_rows'),
        (16, 'upspru_dynamics.core.model', '_MAX_CHUNK'),
        (16, 'upspru_dynamics.core.state', '_parse')]
    assert private_uses(devkit) == [(9, 'bench.bench_node', '_Driver'),
                                    (9, 'test.unit.test_bags', '_helper')]


def test_planted_private_attribute_reads_are_seen(plant):
    """Another object's (or class's) private attribute is seen, also by getattr; our own not."""
    core = plant('upspru_dynamics.core.planted', PLANTED_CORE)
    assert private_attribute_uses(core) == [
        (17, 'RobotModel._y'), (17, 'obj._x'), (23, 'model._chunk_rows'), (31, 'node._server'),
        (31, 'node._sync'), (31, 'other._x')]


def test_a_module_and_its_package_top_may_use_its_privates():
    """model.py reading its own privates, and core/__init__ re-exporting them, pass."""
    assert may_read_privates('upspru_dynamics.core.model', 'upspru_dynamics.core.model')
    assert may_read_privates('upspru_dynamics.core', 'upspru_dynamics.core.model')
    assert not may_read_privates('upspru_dynamics.core.state', 'upspru_dynamics.core.model')
    assert not may_read_privates('upspru_dynamics.logic', 'upspru_dynamics.core.model')


def test_bare_test_module_names_are_test_modules():
    """``from test_bags import ...`` and ``import conftest`` are imports of test/."""
    assert ours('test_bags', 'bench.bench_bags') == 'test.unit.test_bags'
    assert ours('conftest', 'devkit.harness') == 'test.conftest'
    assert ours('numpy.linalg', 'test.unit.test_bags') is None
