"""
Every code block of README.md and doc/ runs as written, as a new user would run it.

Python blocks of one file run in order in one namespace (a later block may
use an earlier one's names); shell blocks run with bash in the same
scratch directory, with the venv's ``python`` first on PATH and ``config/``
reachable as in the repository root; each file has a scratch directory of
its own, so the files are independent (they may run in parallel). A block
that cannot run here (it needs
the ``ros2`` CLI, or takes minutes) is preceded by a comment
``<!-- not run: the reason -->``; a block in any other language is data
(YAML, CSV, program output) and is only checked to be labelled.
"""

import contextlib
import io
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]
FILES = [REPO / 'README.md'] + sorted((REPO / 'doc').glob('*.md'))
RUN = {'python': 'python', 'bash': 'bash', 'sh': 'bash'}
DATA = {'text', 'yaml', 'csv', 'console', 'xml', 'ini', 'diff'}
SKIP = re.compile(r'<!--\s*not run(?: here)?:\s*(\S[^>]*?)\s*-->\s*$')
FENCE = re.compile(r'^```(\S*)\s*$')


def blocks(path):
    """Yield (line, language, code, skip reason or None) of every fenced block in ``path``."""
    lines = path.read_text().splitlines()
    k = 0
    while k < len(lines):
        match = FENCE.match(lines[k])
        if not match:
            k += 1
            continue
        start, language = k, match.group(1)
        end = next(j for j in range(k + 1, len(lines)) if lines[j].startswith('```'))
        before = next((lines[j] for j in range(start - 1, -1, -1) if lines[j].strip()), '')
        skip = SKIP.match(before.strip())
        yield start + 1, language, '\n'.join(lines[start + 1:end]), \
            skip.group(1) if skip else None
        k = end + 1


CASES = [(path, line, language, code, skip)
         for path in FILES for line, language, code, skip in blocks(path)]


def test_every_block_is_labelled_and_every_skip_says_why():
    assert CASES, 'no code blocks found'
    for path, line, language, _, skip in CASES:
        where = f'{path.relative_to(REPO)}:{line}'
        assert language in RUN or language in DATA, f'{where}: label the block ({language!r})'
        assert skip is None or len(skip) > 10, f'{where}: say why the block is not run'


@pytest.fixture
def scratch(tmp_path):
    """Make a working directory like the repository root: config/ there, nothing else."""
    (tmp_path / 'config').symlink_to(REPO / 'config')
    return tmp_path


RUNNABLE = [p for p in FILES if any(c[0] == p and c[2] in RUN and c[4] is None for c in CASES)]


@pytest.mark.parametrize('path', RUNNABLE, ids=lambda p: str(p.relative_to(REPO)))
def test_the_blocks_of_a_file_run_as_written(path, scratch, monkeypatch):
    monkeypatch.chdir(scratch)
    monkeypatch.setenv('MPLBACKEND', 'Agg')
    env = dict(os.environ, PATH=str(Path(sys.executable).parent) + os.pathsep
               + os.environ.get('PATH', ''), MPLBACKEND='Agg')
    namespace = {'__name__': '__doc_block__'}
    ran = 0
    for line, language, code, skip in (c[1:] for c in CASES if c[0] == path):
        if skip is not None or language not in RUN:
            continue
        where = f'{path.relative_to(REPO)}:{line}'
        if RUN[language] == 'python':
            with contextlib.redirect_stdout(io.StringIO()):
                try:
                    exec(compile(code, where, 'exec'), namespace)
                except Exception as exc:            # noqa: B902 (report any failure)
                    pytest.fail(f'{where}: {type(exc).__name__}: {exc}')
        else:
            run = subprocess.run(['bash', '-e', '-o', 'pipefail', '-c', code], cwd=scratch,
                                 env=env, capture_output=True, text=True, timeout=300)
            assert run.returncode == 0, f'{where} exited {run.returncode}:\n{run.stderr[-2000:]}'
        ran += 1
    assert ran, f'{path.relative_to(REPO)}: no block ran'
