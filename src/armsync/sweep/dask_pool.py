"""Chunk tasks on Dask distributed: a LocalCluster sized to the machine, or an existing
scheduler's cluster (``--scheduler ADDRESS``).

:class:`ChunkRunner` submits one task per chunk of a sweep and yields the results as they
finish. What it guarantees, and how:

- **Workers keep their state.** Each worker is a long-lived process with one thread
  (``threads_per_worker=1``), never restarted between tasks: no memory limit (a nanny restarts
  a worker over its limit, which would throw away its compiled solves) and no lifetime. A
  worker caches what it rebuilt (the scenario, the compiled solve) across tasks.
- **Same environment as the client.** Every worker of our LocalCluster runs this module as
  its *preload* (:func:`dask_setup`): armsync imported (float64, ``EQX_ON_ERROR``), the
  client's JAX compilation cache (``ARMSYNC_JAX_CACHE`` passed through the worker's
  environment), the worker pinned to one core. Workers of an existing cluster get the same
  configuration, not the pinning, from :class:`ArmsyncWorkerSetup` (a WorkerPlugin).
- **One core per worker.** XLA:CPU splits kernels of a few thousand elements over every core
  a process may use, and the hand-offs between its threads cost more than they save: one B2
  chunk (256 stacked runs, 1,536 agents) took 34.7 ms per run on 2 cores and 17.7 ms pinned
  to one (benchmarks/README.md, B2). So worker ``i`` runs on the ``i``-th core the client
  may use, pinned before JAX makes its CPU client (at the first computation).
- **A worker that dies has its task run again.** The scheduler of our LocalCluster reports a
  task whose worker died at once (``allowed_failures=0``), and the runner resubmits it, up
  to ``retries`` times, logging each; the nanny starts a fresh worker meanwhile. (An existing
  scheduler first applies its own ``distributed.scheduler.allowed-failures``.) A task that
  raises is not rerun: a chunk's failure is deterministic.
- **A killed client leaves no process behind.** Our LocalCluster's scheduler and nannies
  live in the client process; only the worker processes are separate, and each exits by
  itself when the client dies (see :func:`_exit_with_parent` for the choice of mechanism).
  SIGINT (KeyboardInterrupt) and SIGTERM (turned into SystemExit while the runner is open,
  unless the program has its own handler) unwind through ``__exit__``, which closes the
  cluster.
- **Nobody else can use our cluster.** Its scheduler, nannies, workers and our client share
  one TLS certificate made for this sweep (:meth:`distributed.Security.temporary`, held in
  memory): every connection is TLS and both ends must present that certificate, so another
  process on the machine cannot connect (and so cannot run code in the workers or, through
  ``run_on_scheduler``, in this process). Every socket listens on 127.0.0.1 only, and the
  scheduler's HTTP server serves the dashboard alone (no JSON, info, proxy or API routes).
  An existing ``--scheduler`` is secured by whoever runs it; a plain ``tcp://`` one is
  logged as open to anyone who reaches it (:func:`plain_scheduler_warning`).
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time

from distributed.diagnostics.plugin import WorkerPlugin

from armsync.errors import ArmsyncError
from armsync.validate import is_integral

__all__ = ["ArmsyncWorkerSetup", "ChunkRunner", "check_scheduler_address", "dask_setup",
           "plain_scheduler_warning", "usable_cores"]

PRELOAD = __name__
# How long to wait for an existing scheduler to answer and to have a worker.
CONNECT_TIMEOUT_S = 10.0
WORKER_WAIT_S = 30.0
# How often a worker checks that its parent (the client) is alive.
PARENT_POLL_S = 0.5
DASHBOARD_PORT = 8787
# Every socket of our LocalCluster: nothing off this machine needs to reach a sweep.
LOOPBACK = "127.0.0.1"
# What the HTTP servers of our LocalCluster serve: the dashboard's own pages are added by
# distributed when bokeh is there and need only the static files; a sweep needs none of the
# default routes (metrics, JSON, info pages, the proxy) nor an opt-in one such as
# distributed.http.scheduler.api (which retires workers), and none of them asks for a login.
DASHBOARD_ROUTES = ("distributed.http.statics",)
# Address schemes whose comms are encrypted and authenticated by certificates.
SECURE_SCHEMES = ("tls", "wss")
# Dask's loggers that report routine events (a worker restarted, a task cancelled) at INFO.
DASK_LOGGERS = ("distributed", "dask")


def usable_cores() -> list[int] | None:
    """The cores this process may run on, sorted; None where the platform cannot tell."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    return sorted(os.sched_getaffinity(0))


class ChunkRunner:
    """Chunk tasks on Dask distributed: a LocalCluster of ``workers`` single-threaded worker
    processes (each pinned to one core, see the module docstring for why), or
    the cluster of an existing scheduler (``scheduler="tls://host:port"``, whose workers are
    used as they are; ``workers`` is then ignored; this client's certificate comes from the
    Dask configuration, and a plain ``tcp://`` address is logged as open to any client).

    ``workers=None``: one worker per core this process may use. ``retries``: how many times
    a task whose worker died is run again before the sweep gives up. ``log``: where the
    runner's lines go (the dashboard address, a retried task).

    Use it as a context manager; ``__exit__`` closes the client and, if ours, the cluster.
    """

    def __init__(self, *, workers: int | None = None, scheduler: str | None = None,
                 retries: int = 3, log=print):
        if workers is not None and not (is_integral(workers) and workers >= 1):
            raise ArmsyncError(f"--workers {workers!r}: expected an integer >= 1")
        if scheduler is not None:
            check_scheduler_address(scheduler)
        if not (is_integral(retries) and retries >= 0):
            raise ArmsyncError(f"retries {retries!r}: expected an integer >= 0")
        self.workers = None if workers is None else int(workers)
        self.scheduler = scheduler
        self.retries = int(retries)
        self.log = log
        self.dashboard: str | None = None
        self.client = None
        self.cluster = None
        self._unfinished = 0
        self._previous_sigterm = None

    # --- opening and closing -------------------------------------------------------------
    def __enter__(self) -> ChunkRunner:
        for name in DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.WARNING)
        try:
            if self.scheduler is None:
                self._start_local()
            else:
                self._connect()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        self._catch_sigterm()
        where = (f"LocalCluster of {self.n_workers} single-threaded workers"
                 + (", one core each" if usable_cores() else "")
                 + f", on {LOOPBACK} over TLS with a certificate made for this sweep"
                 if self.cluster
                 else f"the cluster of {self.scheduler}, {self.n_workers} workers")
        dash = self.dashboard or "none (install bokeh for one)"
        self.log(f"dask: {where}; dashboard: {dash}")
        return self

    def __exit__(self, *exc) -> None:
        self._restore_sigterm()
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        # Closing with tasks still running is expected here (an error, an interrupt): the
        # nannies' "still alive after 4.0 seconds, killing" is how it is done, not news.
        quiet = _Quiet()
        for closing in (client, cluster):
            if closing is None:
                continue
            try:
                closing.close()
            except Exception as err:  # closing must not hide the error that got us here
                self.log(f"dask: closing {type(closing).__name__}: {err}")
        quiet.restore()
        if cluster is not None:
            logging.getLogger("distributed.scheduler").removeFilter(_drop_task_noise)

    def _start_local(self):
        import dask
        from distributed import Client, LocalCluster, Security

        from armsync.config import ensure_configured

        n = self.workers or len(usable_cores() or range(os.cpu_count() or 1))
        cache = ensure_configured()["cache_dir"]
        # Mutual TLS: distributed's TLS listeners require the peer's certificate
        # (verify_mode CERT_REQUIRED) and, with require_encryption, refuse plain tcp://.
        security = Security.temporary()
        routes = list(DASHBOARD_ROUTES) if _has_bokeh() else []
        with dask.config.set({
            # One task per worker at a time: a worker holds no queued chunk that its death
            # would take down with it, and a free worker takes the next chunk.
            "distributed.scheduler.worker-saturation": 1.0,
            "distributed.worker.daemon": True,
            # Read here by the scheduler, and by each worker from its nanny's copy of this
            # configuration: the routes of the user's own Dask configuration do not apply.
            "distributed.scheduler.http.routes": routes,
            "distributed.worker.http.routes": [],
        }):
            self.cluster = LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, memory_limit=0,
                host=LOOPBACK, protocol="tls://", security=security,
                silence_logs=logging.WARNING, dashboard_address=_dashboard_address(),
                scheduler_kwargs=dict(allowed_failures=0, dashboard=_has_bokeh()),
                preload=[PRELOAD],
                env={"ARMSYNC_JAX_CACHE": cache or "off"})
            self.client = Client(self.cluster, security=security, set_as_default=False)
        self.client.wait_for_workers(n)
        # The scheduler reports each task whose worker died at ERROR; run() retries it and
        # says so in one line of its own.
        logging.getLogger("distributed.scheduler").addFilter(_drop_task_noise)
        self.dashboard = self.cluster.dashboard_link if _has_bokeh() else None

    def _connect(self):
        from distributed import Client

        warning = plain_scheduler_warning(self.scheduler)
        if warning:
            self.log(warning)
        else:
            _check_client_tls(self.scheduler)
        try:
            # No security given: the client's comes from the user's Dask configuration
            # (distributed.comm.tls.*, distributed.comm.require-encryption, or a
            # distributed.client.security-loader), as for any Dask client.
            self.client = Client(self.scheduler, timeout=CONNECT_TIMEOUT_S,
                                 set_as_default=False)
        except (OSError, TimeoutError) as err:
            raise ArmsyncError(f"--scheduler {self.scheduler!r}: could not connect ({err}); "
                               "expected the address of a running Dask scheduler, e.g. "
                               "tcp://127.0.0.1:8786") from err
        try:
            self.client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError as err:
            raise ArmsyncError(f"--scheduler {self.scheduler!r}: no worker joined in "
                               f"{WORKER_WAIT_S:g} s; start one with `dask worker "
                               f"{self.scheduler} --nthreads 1`") from err
        try:
            self.client.register_plugin(ArmsyncWorkerSetup(), name="armsync-setup")
        except Exception as err:  # raised in a worker: most often armsync is not there
            raise ArmsyncError(f"--scheduler {self.scheduler!r}: its workers could not set "
                               f"up armsync ({type(err).__name__}: {err}); they need armsync "
                               "installed in their Python environment") from err
        if self.workers is not None:
            self.log(f"dask: --workers {self.workers} ignored: the cluster of "
                     f"{self.scheduler} has its own workers")
        services = self.client.scheduler_info(n_workers=0).get("services", {})
        self.dashboard = self.client.dashboard_link if "dashboard" in services else None

    def _catch_sigterm(self):
        """SIGTERM as SystemExit while the runner is open, so ``__exit__`` closes the
        cluster; only in the main thread, and only where nobody handles SIGTERM already."""
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return

        def stop(signum, frame):
            raise SystemExit(128 + signum)

        self._previous_sigterm = signal.signal(signal.SIGTERM, stop)

    def _restore_sigterm(self):
        if self._previous_sigterm is not None:
            signal.signal(signal.SIGTERM, self._previous_sigterm)
            self._previous_sigterm = None

    # --- state ---------------------------------------------------------------------------
    @property
    def n_workers(self) -> int:
        """Workers connected to the scheduler now (0 before ``__enter__``)."""
        return 0 if self.client is None else len(self.client.nthreads())

    @property
    def running(self) -> int:
        """Tasks started and not finished: the unfinished tasks of the current ``run``, at
        most one per worker thread (the scheduler hands a free thread the next task at
        once, so every thread is busy while tasks wait)."""
        if self.client is None or not self._unfinished:
            return 0
        return min(self._unfinished, sum(self.client.nthreads().values()))

    # --- running -------------------------------------------------------------------------
    def run(self, fn, tasks: list[tuple], *, names: list[str] | None = None):
        """Submit ``fn(*task)`` for every task (``pure=False``: each is run, never served
        from a result already there). Yields ``(i, result)`` as each task finishes, ``i``
        its index into ``tasks``.

        A task whose worker dies is submitted again, up to ``retries`` times. A task that
        raises (or whose worker died once too often) raises :class:`ArmsyncError` naming
        the task (``names[i]``, default ``"task i"``) and the cause, after cancelling the
        tasks not finished. Leaving the loop early (a break, an interrupt) cancels them
        too."""
        if self.client is None:
            raise ArmsyncError("ChunkRunner.run: the runner is not open; use it in a "
                               "`with ChunkRunner(...) as runner:` block")
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        tasks = [tuple(t) for t in tasks]
        names = list(names) if names is not None else [f"task {i}" for i in range(len(tasks))]
        if len(names) != len(tasks):
            raise ArmsyncError(f"ChunkRunner.run: {len(names)} names for {len(tasks)} tasks")
        if not tasks:
            return
        index, deaths = {}, [0] * len(tasks)

        def submit(i):
            future = self.client.submit(fn, *tasks[i], pure=False, retries=0)
            index[future.key] = i
            return future

        pending = {i: submit(i) for i in range(len(tasks))}
        self._unfinished = len(pending)
        completed = as_completed(list(pending.values()), loop=self.client.loop)
        try:
            for future in completed:
                i = index.pop(future.key)
                if future.status == "finished":
                    result = future.result()
                    del pending[i]
                    self._unfinished = len(pending)
                    future.release()
                    yield i, result
                    continue
                if future.status == "cancelled":
                    raise ArmsyncError(f"{names[i]}: cancelled by the cluster (did the "
                                       "scheduler go away?)")
                err = future.exception()
                if isinstance(err, KilledWorker) and deaths[i] < self.retries:
                    deaths[i] += 1
                    self.log(f"dask: a worker died holding {names[i]}; running it again "
                             f"({deaths[i]} of {self.retries} retries)")
                    pending[i] = submit(i)
                    completed.add(pending[i])
                    continue
                if isinstance(err, KilledWorker):
                    raise ArmsyncError(f"{names[i]}: a worker holding it died "
                                       f"{deaths[i] + 1} times; giving up") from err
                raise ArmsyncError(f"{names[i]} failed: {type(err).__name__}: {err}") from err
        finally:
            self._unfinished = 0
            if pending and self.client is not None:
                self.client.cancel(list(pending.values()))


class ArmsyncWorkerSetup(WorkerPlugin):
    """WorkerPlugin for the workers of an existing cluster: armsync's JAX configuration
    (float64, the compilation cache) before the first task. Not pinned: those workers are
    the cluster owner's to place."""

    idempotent = True

    def setup(self, worker):
        from armsync.config import ensure_configured

        ensure_configured()



def check_scheduler_address(address) -> str:
    """``address`` (``--scheduler``) if it reads as a Dask scheduler's address,
    SCHEME://HOST:PORT (SCHEME one of Dask's comm backends, tcp:// where left out; PORT in
    1..65535), else ArmsyncError naming it: before, 'not a url' was tried as a host for 20 s
    and ended in a traceback."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port
    from distributed.comm.registry import backends

    expected = "expected a scheduler address SCHEME://HOST:PORT, e.g. tcp://127.0.0.1:8786"
    if not isinstance(address, str) or not address.strip():
        raise ArmsyncError(f"--scheduler {address!r}: {expected}")
    try:
        scheme, location = parse_address(address)
        if scheme not in backends:
            raise ValueError(f"unknown scheme {scheme!r}; Dask knows "
                             f"{', '.join(sorted(backends))}")
        if scheme != "inproc":  # in-process addresses have no port
            host, port = parse_host_port(location)
            if not host or any(ch.isspace() for ch in host):
                raise ValueError(f"host {host!r} is not a host name or address")
            if not 1 <= int(port) <= 65535:
                raise ValueError(f"port {port} is outside 1..65535")
    except (ValueError, TypeError) as exc:
        raise ArmsyncError(f"--scheduler {address!r}: {exc}; {expected}") from None
    return address


def plain_scheduler_warning(address: str) -> str | None:
    """The line to log for a ``--scheduler`` address whose comms are neither encrypted nor
    authenticated (``tcp://``, or no scheme where Dask's default scheme is tcp); None for
    ``tls://`` and ``wss://``."""
    from distributed.comm import parse_address

    scheme, _ = parse_address(address)
    if scheme in SECURE_SCHEMES:
        return None
    return (f"dask: warning: --scheduler {address!r} is plain {scheme}://: the scheduler "
            "accepts any client that can reach it, and a client can run code in every "
            "worker and in the scheduler; start the cluster with TLS (--tls-ca-file, "
            "--tls-cert, --tls-key) and give this client a certificate "
            "(docs/batch.md, \"Security\")")


def _check_client_tls(address: str) -> None:
    """Raise ArmsyncError where a TLS ``--scheduler`` address meets a Dask configuration
    that gives this client no certificate, or files it cannot load (Dask would fail with a
    TypeError, or an OSError naming no setting)."""
    import dask
    from distributed import Security

    if dask.config.get("distributed.client.security-loader", None):
        return  # the loader gives the client its security when it connects
    where = (f"--scheduler {address!r}: a TLS address, so this client needs a certificate: "
             "the Dask configuration's distributed.comm.tls.ca-file, "
             "distributed.comm.tls.client.cert and distributed.comm.tls.client.key "
             "(docs/batch.md, \"Security\")")
    try:
        context = Security().get_connection_args("client")["ssl_context"]
    except OSError as err:  # a file missing or not a certificate / key
        raise ArmsyncError(f"{where}: could not load them ({err})") from err
    if context is None:
        raise ArmsyncError(f"{where}; they are not all set")


# --- in each worker process of our LocalCluster ---------------------------------------------
def dask_setup(worker) -> None:
    """Preload of our LocalCluster's workers (Dask calls it in the worker process before
    the worker takes a task): exit with the client, the client's JAX configuration, one
    core. Returns nothing."""
    from armsync.config import ensure_configured

    _exit_with_parent()
    # A task that raises reaches the client, which raises ArmsyncError naming the task and
    # the cause; the worker's own "Compute Failed" record would repeat it as a traceback.
    for name in ("distributed.worker", "distributed.worker.state_machine"):
        logging.getLogger(name).addFilter(_drop_task_noise)
    ensure_configured()   # the cache folder comes through ARMSYNC_JAX_CACHE
    cores = usable_cores()
    if cores and is_integral(worker.name):
        _pin_all_threads(cores[int(worker.name) % len(cores)])


def _drop_task_noise(record: logging.LogRecord) -> bool:
    """False (drop) for Dask's records of a task that raised, was cancelled, or lost its
    worker: :meth:`ChunkRunner.run` reports each of them itself."""
    text = str(record.msg)
    return not (text.startswith("Compute Failed") or text.startswith("Task %s marked as failed")
                or "ended with CancelledError" in text
                or "ended with CancelledError" in str(record.args))


class _Quiet:
    """Dask's loggers at ERROR until :meth:`restore`."""

    def __init__(self):
        self.levels = {name: logging.getLogger(name).level for name in DASK_LOGGERS}
        for name in DASK_LOGGERS:
            logging.getLogger(name).setLevel(logging.ERROR)

    def restore(self):
        for name, level in self.levels.items():
            logging.getLogger(name).setLevel(level)


def _exit_with_parent() -> None:
    """Exit this process as soon as its parent (the client, where our LocalCluster's nanny
    lives) is gone, by a daemon thread that polls ``os.getppid()``.

    Not ``prctl(PR_SET_PDEATHSIG)``: Linux sends that signal when the *thread* that forked
    the child exits, not the process, and distributed forks its workers from a per-process
    helper thread (``AsyncProcess._watch_message_queue``) whose lifetime is its own affair;
    the signal is also Linux-only. The parent's PID is what matters and is read the same
    way on every POSIX system. (distributed also closes a pipe that makes the worker exit;
    this does not rely on it.)"""
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)  # the client is gone: nothing to hand results to

    threading.Thread(target=watch, name="armsync-parent-watch", daemon=True).start()


def _pin_all_threads(core: int) -> None:
    """Pin every thread of this process to ``core`` (threads made later inherit it), before
    JAX makes its CPU client at the first computation."""
    tasks = "/proc/self/task"
    tids = [int(t) for t in os.listdir(tasks)] if os.path.isdir(tasks) else [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, {core})
        except OSError:  # a thread that ended meanwhile
            pass


def _has_bokeh() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


def _dashboard_address() -> str:
    """Where the scheduler's HTTP server listens, on the loopback interface: with bokeh (the
    dashboard) Dask's dashboard port where it is free, else any free port; without bokeh
    (no dashboard, no routes) any free port, not 8787 with a warning when that is taken."""
    if not _has_bokeh():
        return f"{LOOPBACK}:0"
    with socket.socket() as probe:
        try:
            probe.bind((LOOPBACK, DASHBOARD_PORT))
        except OSError:
            return f"{LOOPBACK}:0"
    return f"{LOOPBACK}:{DASHBOARD_PORT}"
