"""
The layers are folders, and imports only run down them (doc/architecture.md).

The import graph is read from the source with ``ast`` (every import, also
the ones inside functions), so the test needs neither ROS nor the modules'
own imports to work.
"""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ('upspru_dynamics', 'msg_adapters')

#: Layer of each folder, lowest first; a module may import its own layer and those below.
RANK = {
    'upspru_dynamics.core': 0,
    'upspru_dynamics': 0,                  # the package's top: re-exports the core
    'upspru_dynamics.logic': 1,
    'msg_adapters': 2,
    'upspru_dynamics.analysis': 3,
    'upspru_dynamics.nodes': 3,
    'upspru_dynamics.testing': 4,
    'upspru_dynamics.__main__': 4,
}
#: Layers of one rank that must not import each other.
SIBLINGS = {('upspru_dynamics.analysis', 'upspru_dynamics.nodes'),
            ('upspru_dynamics.nodes', 'upspru_dynamics.analysis')}
ROS_PREFIXES = ('rclpy', 'rosidl', 'rmw', 'ament_', 'builtin_interfaces')
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')


def module_name(path):
    parts = list(path.relative_to(REPO).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def modules():
    """Map module name -> (path, is_package) for every module of our two packages."""
    found = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob('*.py')):
            found[module_name(path)] = (path, path.name == '__init__.py')
    return found


MODULES = modules()


def imports_of(name):
    """Return (imported module, line) of every import in module ``name``, relative resolved."""
    path, is_package = MODULES[name]
    base = name.split('.') if is_package else name.split('.')[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[:len(base) - node.level + 1]
                target = '.'.join(anchor + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:          # 'from pkg import module' names a module
                candidate = f'{target}.{alias.name}'
                found.append((candidate if candidate in MODULES else target, node.lineno))
    return found


def layer(name):
    """Return the RANK key that owns module ``name`` (longest prefix)."""
    owners = [key for key in RANK if name == key or name.startswith(key + '.')]
    return max(owners, key=len)


def is_ros(target):
    top = target.split('.')[0]
    return top.startswith(ROS_PREFIXES) or top.endswith(ROS_SUFFIXES)


GRAPH = {name: [(t, line) for t, line in imports_of(name) if t in MODULES] for name in MODULES}


def test_the_walk_sees_every_layer():
    assert {layer(name) for name in MODULES} == set(RANK)
    assert len(MODULES) > 40


@pytest.mark.parametrize('name', sorted(MODULES))
def test_imports_run_only_downward(name):
    mine = layer(name)
    for target, line in GRAPH[name]:
        theirs = layer(target)
        assert RANK[theirs] <= RANK[mine] and (mine, theirs) not in SIBLINGS, \
            f'{name}:{line} imports {target} ({theirs} is not below {mine})'


@pytest.mark.parametrize('name', sorted(n for n in MODULES
                                        if layer(n) in ('upspru_dynamics.core', 'upspru_dynamics',
                                                        'upspru_dynamics.logic')))
def test_core_and_logic_import_no_ros(name):
    for target, line in imports_of(name):
        assert not is_ros(target), f'{name}:{line} imports {target}: this layer is ROS-free'
        if layer(name) != 'upspru_dynamics.logic':
            assert not target.startswith('msg_adapters'), \
                f'{name}:{line} imports {target}: the core knows nothing of messages'


@pytest.mark.parametrize('name', sorted(MODULES))
def test_no_module_reads_another_modules_private_names(name):
    path, _ = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            private = [a.name for a in node.names if a.name.startswith('_')
                       and not a.name.startswith('__')]
            assert not private, f'{name}:{node.lineno} imports private {private}'


def test_there_is_no_circle():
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


def test_a_planted_upward_import_and_circle_are_seen(monkeypatch):
    monkeypatch.setitem(GRAPH, 'upspru_dynamics.core.state',
                        GRAPH['upspru_dynamics.core.state'] + [('upspru_dynamics.core.model', 1)])
    with pytest.raises(pytest.fail.Exception, match='import circle'):
        test_there_is_no_circle()
    monkeypatch.setitem(GRAPH, 'upspru_dynamics.core.model',
                        GRAPH['upspru_dynamics.core.model']
                        + [('upspru_dynamics.logic.watchdog', 1)])
    with pytest.raises(AssertionError, match='is not below'):
        test_imports_run_only_downward('upspru_dynamics.core.model')
