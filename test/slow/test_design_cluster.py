"""
``design`` on real Dask clusters: 1 and 2 local workers, a separate scheduler, kills, resume.

Each study runs the command line in a process of its own. The same seed must
give the same files (pareto.csv, history.csv, designs/) with one and two
local workers, with a ``dask scheduler`` and two ``dask worker`` processes
started here on 127.0.0.1 (one of them killed mid-run), and after the
study's process group is killed and the study resumed. Every process
started here is stopped here.
"""

import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import time

from devkit.design_study import MOTORS, write_space, write_tasks
import psutil
import pytest

BUDGET = 300
TIMEOUT = 240.0             # [s] for any one study


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Two tasks of 4,001 rows (1 kHz) and the small space (81 workspace poses)."""
    root = tmp_path_factory.mktemp('cluster')
    tasks = [str(p) for p in write_tasks(root, rate=1000.0)]
    return {'root': root, 'tasks': tasks, 'space': str(write_space(root / 'space.yaml'))}


def argv(files, output, *extra):
    """Return the command line of the study into ``output``."""
    return [sys.executable, '-m', 'upspru_dynamics', 'design', *files['tasks'], '-o',
            str(output), '--space', files['space'], '--motors', str(MOTORS), '--budget',
            str(BUDGET), '--seed', '5', *extra]


def run(files, output, *extra):
    """Run a study to its end; returns its stdout."""
    done = subprocess.run(argv(files, output, *extra), capture_output=True, text=True,
                          timeout=TIMEOUT)
    assert done.returncode == 0, done.stderr
    return done.stdout


def results(directory):
    """Return the text of every result file, by name."""
    directory = Path(directory)
    out = {name: (directory / name).read_text() for name in ('pareto.csv', 'history.csv')}
    out.update({f'designs/{p.name}': p.read_text()
                for p in sorted((directory / 'designs').iterdir())})
    return out


@pytest.fixture(scope='module')
def reference(files):
    """Run the study on a local cluster of two workers: its files."""
    out = files['root'] / 'two'
    stdout = run(files, out, '--workers', '2')
    assert 'a local Dask cluster of 2 worker process(es)' in stdout
    return results(out)


def test_one_local_worker_gives_the_same_front(files, reference):
    """--workers 1: the same files, byte for byte."""
    out = files['root'] / 'one'
    assert 'of 1 worker process(es)' in run(files, out, '--workers', '1')
    assert results(out) == reference


def free_port():
    """Return a TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def stop(processes):
    """Stop the processes started here (their own process groups): SIGTERM, then SIGKILL."""
    for p in processes:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + 15.0
    for p in processes:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10.0)


def start(command, log):
    """Start a command in its own process group, its output to ``log``."""
    with open(log, 'w') as handle:
        return subprocess.Popen(command, stdout=handle, stderr=subprocess.STDOUT,
                                start_new_session=True)


def wait_until(condition, what, timeout=60.0):
    """Poll ``condition()`` every 20 ms until true; fail naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.02)


@pytest.fixture
def scheduler(files):
    """Start a ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1."""
    dask = str(Path(sys.executable).with_name('dask'))
    address = f'tcp://127.0.0.1:{free_port()}'
    root = files['root']
    processes = [start([dask, 'scheduler', '--host', '127.0.0.1', '--port',
                        address.rsplit(':', 1)[1], '--no-dashboard'], root / 'scheduler.log')]
    try:
        from distributed import Client
        wait_until(lambda: _listening(address), 'the scheduler')
        processes += [start([dask, 'worker', address, '--nthreads', '1', '--host', '127.0.0.1',
                             '--no-dashboard', '--name', f'w{k}'], root / f'worker{k}.log')
                      for k in range(2)]
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, processes
    finally:
        stop(processes)


def _listening(address):
    host, port = address[len('tcp://'):].rsplit(':', 1)
    try:
        with socket.create_connection((host, int(port)), timeout=0.5):
            return True
    except OSError:
        return False


def test_a_separate_scheduler_gives_the_same_front_even_when_a_worker_dies(
        files, reference, scheduler):
    """--scheduler with two dask workers; one worker process killed mid-run: the same files."""
    address, processes = scheduler
    out = files['root'] / 'remote'
    study = subprocess.Popen(argv(files, out, '--scheduler', address), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_until(lambda: (out / 'checkpoint.pkl').exists() or study.poll() is not None,
                   'the first checkpoint', TIMEOUT)
        worker = [c for c in psutil.Process(processes[1].pid).children()   # not the
                  if any('spawn_main' in a for a in c.cmdline())]          # resource tracker
        assert len(worker) == 1, 'the dask worker has no worker process'
        worker[0].kill()
        stdout, stderr = study.communicate(timeout=TIMEOUT)
    finally:
        stop([study])
    assert study.returncode == 0, stderr
    assert f'the Dask scheduler {address}' in stdout
    assert 'workers lost during the run: 1 (Dask reran their tasks' in stdout
    assert results(out) == reference


def test_resume_after_a_kill_gives_the_same_front(files, reference):
    """The study's whole process group killed after a checkpoint, then --resume: the same files."""
    out = files['root'] / 'killed'
    study = subprocess.Popen(argv(files, out, '--workers', '2'), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_until(lambda: (out / 'checkpoint.pkl').exists() or study.poll() is not None,
                   'the first checkpoint', TIMEOUT)
        time.sleep(0.3)
        assert study.poll() is None, 'the study ended before it could be killed'
        os.killpg(study.pid, signal.SIGKILL)
        study.wait(timeout=30)
    finally:
        stop([study])
    left = {p.name for p in out.iterdir()}
    assert 'pareto.csv' not in left and 'checkpoint.pkl' in left, left
    stdout = run(files, out, '--workers', '2', '--resume')
    assert 'by this run' in stdout
    assert results(out) == reference


def _worker_settings():
    """Return the Dask settings of ``cluster.LOCAL_CONFIG`` as this worker sees them."""
    import dask
    from upspru_dynamics.analysis.cluster import LOCAL_CONFIG
    return {key: dask.config.get(key) for key in LOCAL_CONFIG}


def test_the_local_workers_run_with_the_slowed_housekeeping():
    """Local workers get ``LOCAL_CONFIG`` (the profiler off, ...); this process keeps its own."""
    import dask
    import distributed  # noqa: F401 (its defaults into dask.config)
    from upspru_dynamics.analysis.cluster import Cluster, LOCAL_CONFIG
    before = {key: dask.config.get(key) for key in LOCAL_CONFIG}
    cluster = Cluster(workers=1)
    try:
        seen = cluster.client.run(_worker_settings)
    finally:
        cluster.close()
    assert list(seen.values()) == [LOCAL_CONFIG]
    assert {key: dask.config.get(key) for key in LOCAL_CONFIG} == before
