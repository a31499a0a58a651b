"""
The Dask cluster of ``design`` (doc/design.md, "Running on a cluster"): local or a running one.

``Cluster(workers=N)`` starts a ``distributed.LocalCluster`` of N worker
processes (one thread each, on 127.0.0.1, no dashboard); ``Cluster(
scheduler='tcp://HOST:8786')`` joins a running scheduler (``dask
scheduler`` and ``dask worker``), refused with a ``ValueError`` when it
does not answer within ``CONNECT_TIMEOUT`` or has no worker.

``context(make, *args)`` puts the study's shared data on the cluster as a
task (a recipe, not scattered data: a worker that dies with it is
recomputed elsewhere); ``run_chunks(function, context, chunks)`` runs one task per
chunk and returns the results in the chunks' order, whichever worker ran
them and whenever they came back. A worker that dies mid-run costs only
time: the scheduler reruns its tasks on the others (or on the worker the
nanny restarts); ``lost_workers`` says how many left unexpectedly.
"""

import logging
import os
import socket
from urllib.parse import urlsplit

#: Seconds to wait for a running scheduler and its first worker.
CONNECT_TIMEOUT = 5.0
#: Chunks per worker thread and generation (load balance against Dask's per-task cost).
CHUNKS_PER_THREAD = 4
#: Environment of the local workers: one BLAS thread (the workers are the parallelism), and
#: freed heap kept for the next batch (``core.allocator``'s policy; Dask's default returns
#: it to the kernel after each task).
WORKER_ENVIRON = {'OMP_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
                  'MALLOC_TRIM_THRESHOLD_': str(64 << 20)}
#: Dask's housekeeping on the local cluster, slowed: with the defaults (each server's event
#: loop checked every 20 ms, memory polled every 100 ms, the workers' profiler sampling every
#: 10 ms) an idle cluster of 2 used 13 % of a core (the scheduler and nannies in this
#: process, the workers), taken from the evaluations once the workers fill the cores; with
#: these 2.5 %. None of them is a design study's: the dashboard is off, and memory limits
#: act within a second.
LOCAL_CONFIG = {'distributed.admin.tick.interval': '200ms',
                'distributed.admin.system-monitor.interval': '2s',
                'distributed.worker.memory.monitor-interval': '1s',
                'distributed.worker.profile.enabled': False}


def _listening(address, timeout):
    """Refuse at once a TCP address where nothing listens (the client would retry to timeout)."""
    parts = urlsplit(address if '://' in address else f'tcp://{address}')
    if parts.scheme not in ('tcp', 'tls'):
        return                             # another transport: the client's own timeout
    try:
        port = parts.port or 8786
        with socket.create_connection((parts.hostname, port), timeout=timeout):
            pass
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ValueError(f'--scheduler {address}: no Dask scheduler answers '
                         f'({reason or type(exc).__name__})') from None


class Cluster:
    """A Dask client on a local cluster or a running scheduler; ``close()`` when done."""

    def __init__(self, workers=None, scheduler=None, timeout=CONNECT_TIMEOUT):
        import dask
        from distributed import Client, LocalCluster
        self.local = None
        self.address = scheduler
        # the client's own logs (a local scheduler's and nannies' too): errors only; the
        # study reports lost workers itself (LocalCluster restores this level on close)
        logging.getLogger('distributed').setLevel(logging.ERROR)
        if scheduler is not None:
            _listening(scheduler, timeout)
            try:
                self.client = Client(scheduler, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ValueError(f'--scheduler {scheduler}: no Dask scheduler answers within '
                                 f'{timeout:g} s ({" ".join(str(exc).split())})') from None
            try:
                self.client.wait_for_workers(1, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                self.client.close()
                raise ValueError(f'--scheduler {scheduler}: the scheduler has no worker '
                                 f'after {timeout:g} s (start one with: dask worker '
                                 f'{scheduler}) ({type(exc).__name__})') from None
        else:
            workers = (os.cpu_count() or 1) if workers is None else workers
            with dask.config.set({'distributed.nanny.pre-spawn-environ': WORKER_ENVIRON,
                                  **LOCAL_CONFIG}):
                self.local = LocalCluster(n_workers=workers, threads_per_worker=1,
                                          processes=True, host='127.0.0.1',
                                          dashboard_address='127.0.0.1:0',
                                          silence_logs=logging.ERROR)
            self.client = Client(self.local)
            self.address = self.local.scheduler_address
        self._removed_before = self._removals()

    def describe(self):
        """Return a line for stdout: where the evaluations run."""
        threads = self.threads()
        if self.local is not None:
            return f'a local Dask cluster of {threads} worker process(es)'
        return f'the Dask scheduler {self.address} ({threads} worker thread(s))'

    def threads(self):
        """Return the number of worker threads the scheduler has now (at least 1)."""
        info = self.client.scheduler_info(n_workers=-1)['workers']
        return max(1, sum(int(w.get('nthreads', 1)) for w in info.values()))

    def context(self, make, *args):
        """Return a future of ``make(*args)`` on the cluster (recomputed if its worker dies)."""
        return self.client.submit(make, *args, pure=False)

    def run_chunks(self, function, context, chunks, label='design'):
        """Return ``[function(context's value, chunk) for chunk in chunks]``, run remotely."""
        futures = self.client.map(function, [context] * len(chunks), chunks, pure=False,
                                  key=[f'{label}-{k}-{os.urandom(4).hex()}'
                                       for k in range(len(chunks))])
        return self.client.gather(futures)

    def _removals(self):
        """Return the unexpected worker removals the scheduler has logged so far."""
        return [msg for _, msg in self.client.get_events('all')
                if isinstance(msg, dict) and msg.get('action') == 'remove-worker'
                and not msg.get('expected')]

    def lost_workers(self):
        """Return how many workers left unexpectedly since this client connected."""
        return len(self._removals()) - len(self._removed_before)

    def close(self):
        """Close the client (and the local cluster it started)."""
        self.client.close()
        if self.local is not None:
            self.local.close()


class InProcess:
    """``Cluster``'s methods run in this process, one chunk after the other (tests, loops)."""

    address = 'in-process'

    def describe(self):
        """Return a line for stdout."""
        return 'this process (no cluster)'

    def threads(self):
        """Return 1: one chunk at a time."""
        return 1

    def context(self, make, *args):
        """Return ``make(*args)`` itself."""
        return make(*args)

    def run_chunks(self, function, context, chunks, label='design'):
        """Return ``[function(context, chunk) for chunk in chunks]``."""
        return [function(context, chunk) for chunk in chunks]

    def lost_workers(self):
        """Return 0: nothing can be lost."""
        return 0

    def close(self):
        """Do nothing (nothing to close)."""
