"""
The README's colcon block, run as written: workspace, build, setup file, ``ros2 run``.

The block runs in bash with the venv first on PATH (as after ``source
.venv/bin/activate``), in a home directory of its own, from the checkout.
There is no ``ros2`` command line here (ros2cli is not on PyPI): a shell
function stands in for ``ros2 run PKG EXE``, doing what it does, running
``<prefix>/lib/PKG/EXE`` with the prefix from the ament index the setup
file exported, and stopping it with SIGINT after a few seconds; the node
must have started, configured from the installed parameter file, and
ended cleanly.
"""

import os
from pathlib import Path
import re
import subprocess
import sys

from devkit import harness

REPO = Path(__file__).resolve().parents[2]
#: Seconds the node runs before the stand-in ros2 stops it.
RUNS = 6

ROS2_RUN = '\n'.join([
    'ros2() {',
    '    [ "$1" = run ] || { echo "ros2 stand-in: only ros2 run is here" >&2; return 2; }',
    '    local package=$2 executable=$3 prefix',
    '    shift 3',
    '    prefix=$(python -c "from ament_index_python import get_package_prefix as p; '
    'print(p(\'$package\'))")',
    '    timeout --preserve-status -s INT %d "$prefix/lib/$package/$executable" "$@"',
    '}', ''])


def readme_colcon_block():
    """Return the README's shell block under 'Building with colcon'."""
    text = (REPO / 'README.md').read_text()
    section = text.split('## Building with colcon', 1)[1]
    return re.search(r'```bash\n(.*?)```', section, re.S).group(1)


def test_the_readme_colcon_block_runs_as_written(tmp_path):
    home = tmp_path / 'home'
    home.mkdir()
    venv_bin = Path(sys.executable).parent
    env = dict(os.environ, HOME=str(home), PATH=f'{venv_bin}:{os.environ["PATH"]}',
               ROS_DOMAIN_ID=str(harness.domain('readme_colcon')), PYTHONUNBUFFERED='1')
    env.pop('AMENT_PREFIX_PATH', None)
    script = 'set -e\n' + ROS2_RUN % RUNS + readme_colcon_block()
    result = subprocess.run(['bash', '-c', script], cwd=REPO, env=env, capture_output=True,
                            text=True, timeout=600)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-3000:]
    assert (home / 'upspru_ws' / 'install' / 'setup.bash').is_file()
    assert 'Finished <<< upspru_dynamics' in output, output[-3000:]
    assert re.search(r'\[dynamics_node\]: serving .*share/upspru_dynamics/config', output)
    assert 'Traceback' not in output, output[-3000:]
