"""
Every executable ends with exit code 0 and no traceback on SIGINT and SIGTERM.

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


@pytest.mark.parametrize('exe', ['demo_setpoints', 'dynamics_node', 'plant_node'])
def test_a_train_of_signals_through_the_whole_shutdown(prefix, exe):
    # SIGINT every 2 ms until the process is gone: signals land in destroy_node, in
    # rclpy's shutdown and while Python finalizes, each a window a single second signal
    # hits only on a loaded machine (a KeyboardInterrupt in Future.__del__, exit -2).
    proc = harness.NodeProcess([harness.executable(prefix, exe), '--ros-args', '-r',
                                f'__ns:=/test_shutdown_train_{exe}'],
                               env=harness.ros_env(DOMAIN, prefix))
    try:
        assert harness.wait_for(lambda: '[INFO]' in proc.output(), 30.0), proc.output()
        time.sleep(0.5)
        assert proc.alive(), proc.output()
        end = time.monotonic() + 10.0
        sent = 0
        while proc.proc.poll() is None and time.monotonic() < end:
            proc.proc.send_signal(signal.SIGINT if sent % 3 else signal.SIGTERM)
            sent += 1
            time.sleep(0.002)
        code = proc.wait(15.0)
    finally:
        proc.stop()
    assert sent >= 2, proc.output()
    assert code == 0, proc.output()
    assert 'Traceback' not in proc.output(), proc.output()
    assert 'Exception ignored' not in proc.output(), proc.output()
