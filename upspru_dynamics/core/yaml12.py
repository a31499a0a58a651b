"""
YAML loading with YAML 1.2 floats: ``1e-6`` is the number 1e-6, not a string.

PyYAML's safe loader resolves plain scalars by YAML 1.1, whose floats need a
dot and a signed exponent: ``1e-6`` and ``2.5e3`` come back as strings. Every
YAML file of the package (robot model, motor catalog, node thresholds) is
read through ``load_yaml``, whose loader replaces that float resolver with
YAML 1.2's (core schema: ``1e-6``, ``1.5E3``, ``.5``, ``5.``, ``.inf``,
``.nan``). Everything else is PyYAML's safe loader (integers, booleans,
null, timestamps unchanged), except that a key repeated in a mapping is an
error (PyYAML keeps the last one silently).
"""

from pathlib import Path
import re

import yaml

_FLOAT_TAG = 'tag:yaml.org,2002:float'
#: YAML 1.2 core-schema floats (a dot or an exponent: plain integers stay ints).
FLOAT_12 = re.compile(r"""^(?:[-+]?[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X)


class Yaml12SafeLoader(yaml.SafeLoader):
    """PyYAML's safe loader with the YAML 1.2 float resolver (``FLOAT_12``), no repeated key."""

    def construct_mapping(self, node, deep=False):
        """Build a mapping; a key written twice is an error (PyYAML keeps the last silently)."""
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == 'tag:yaml.org,2002:merge':
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                repeated = key in seen
                seen.add(key)
            except TypeError:           # an unhashable key: PyYAML's own error follows
                continue
            if repeated:
                raise yaml.constructor.ConstructorError(
                    'while reading a mapping', node.start_mark, f'key {key!r} is repeated',
                    key_node.start_mark)
        return super().construct_mapping(node, deep)


Yaml12SafeLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) if tag != _FLOAT_TAG else (tag, FLOAT_12)
            for tag, regexp in resolvers]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _first in '-+0123456789.':
    _resolvers = Yaml12SafeLoader.yaml_implicit_resolvers.setdefault(_first, [])
    if not any(tag == _FLOAT_TAG for tag, _ in _resolvers):
        _resolvers.insert(0, (_FLOAT_TAG, FLOAT_12))


def load_yaml(text):
    """Parse YAML text (safe: plain data only) with YAML 1.2 floats; ``yaml.YAMLError`` if bad."""
    return yaml.load(text, Loader=Yaml12SafeLoader)


def read_yaml_file(path, what):
    """
    Read and parse a YAML file (``load_yaml``); ``ValueError`` naming the file if it cannot.

    ``what`` names the file's role in the message (``cannot read <what>: ...``).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else \
            f'cannot decode it as UTF-8 ({exc.reason} at byte {exc.start})'
        raise ValueError(f'{path}: cannot read {what}: {reason}') from None
    try:
        return load_yaml(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        what = ': '.join(' '.join(text.split()) for text in (exc.context, exc.problem) if text)
        raise ValueError(f'{path}: not valid YAML{where}: {what}') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: not valid YAML: {" ".join(str(exc).split())}') from None
