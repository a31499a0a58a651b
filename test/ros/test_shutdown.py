"""
Every executable ends with exit code 0 and no traceback on SIGINT and SIGTERM (domain 72).

Also two signals in a row, as ``ros2 launch`` gives on Ctrl-C (the terminal's
SIGINT to the process group, then launch's own to each child), and
demo_setpoints at its full 1 kHz, where a signal often lands mid-publish.
"""

import signal
import time

from devkit import harness
import pytest

DOMAIN = 'shutdown'


@pytest.fixture(scope='module')
def prefix():
    return harness.install_prefix()


@pytest.mark.parametrize('exe', ['demo_setpoints', 'dynamics_node', 'plant_node'])
@pytest.mark.parametrize('signals', [(signal.SIGTERM,), (signal.SIGINT, signal.SIGINT),
                                     (signal.SIGTERM, signal.SIGINT)],
                         ids=['SIGTERM', 'SIGINT-SIGINT', 'SIGTERM-SIGINT'])
def test_signals_end_the_executable_cleanly(prefix, exe, signals):
    proc = harness.NodeProcess([harness.executable(prefix, exe), '--ros-args', '-r',
                                f'__ns:=/test_shutdown_{exe}'],
                               env=harness.ros_env(DOMAIN, prefix))
    try:
        assert harness.wait_for(lambda: '[INFO]' in proc.output(), 30.0), proc.output()
        time.sleep(0.5)                    # spinning (demo_setpoints: publishing at 1 kHz)
        assert proc.alive(), proc.output()
        for sig in signals:
            proc.proc.send_signal(sig)
            time.sleep(0.005)
        code = proc.wait(15.0)
    finally:
        proc.stop()
    assert code == 0, proc.output()
    assert 'Traceback' not in proc.output(), proc.output()
