"""
The registry of test domains (``devkit.domains``): distinct, in range, and used by name.

Every module under test/ros and bench that starts DDS processes names its
domain (``DOMAIN = 'name'``, or a dict of names); each name must be
registered, and no two registered names share a number. The integrators'
example (test_integration_example.py, shown in doc/testing.md) keeps a
plain number, which must be the registry's.
"""

import ast
from pathlib import Path

from devkit import domains
import pytest

REPO = Path(__file__).resolve().parents[2]
MODULES = sorted([*(REPO / 'test' / 'ros').glob('*.py'), *(REPO / 'bench').glob('*.py')])


def domain_names(path):
    """Return the names (strings, or a dict's values) assigned to module-level *DOMAIN(S)."""
    names = []
    for node in ast.parse(path.read_text()).body:
        targets = node.targets if isinstance(node, ast.Assign) else []
        for target in targets:
            pairs = (zip(target.elts, node.value.elts)
                     if isinstance(target, ast.Tuple) and isinstance(node.value, ast.Tuple)
                     else [(target, node.value)])
            for name, value in pairs:
                if isinstance(name, ast.Name) and name.id.endswith(('DOMAIN', 'DOMAINS')):
                    values = value.values if isinstance(value, ast.Dict) else [value]
                    names += [v.value for v in values
                              if isinstance(v, ast.Constant) and isinstance(v.value, str)]
    return names


def test_numbers_are_distinct_and_in_fast_dds_range():
    numbers = list(domains.REGISTRY.values())
    assert len(set(numbers)) == len(numbers), 'two names share a domain'
    assert all(isinstance(n, int) and 0 <= n <= domains.MAX_DOMAIN for n in numbers)


@pytest.mark.parametrize('path', MODULES, ids=lambda p: f'{p.parent.name}/{p.name}')
def test_every_named_domain_is_registered(path):
    for name in domain_names(path):
        assert name in domains.REGISTRY, f'{path.name}: domain {name!r} is not registered'


def test_the_modules_name_most_of_the_registry():
    used = {name for path in MODULES for name in domain_names(path)}
    assert len(used) >= 30, sorted(used)


def test_the_integrators_example_uses_its_registered_number():
    text = (REPO / 'test' / 'ros' / 'test_integration_example.py').read_text()
    assert f"DOMAIN = {domains.of('integration_example')} + int(" in text


def test_an_unknown_name_is_refused_naming_the_known_ones():
    with pytest.raises(KeyError, match='no test domain registered as .*plant_node'):
        domains.of('no_such_module')


@pytest.mark.parametrize('given', [17, '17'], ids=['number', 'digits'])
def test_a_number_or_its_digits_is_a_domain_id(monkeypatch, given):
    from devkit import harness
    monkeypatch.setenv('UPSPRU_TEST_DOMAIN_OFFSET', '3')
    assert harness.domain(given) == 20
    assert harness.domain('bench_node') == domains.of('bench_node') + 3
