"""Where a sweep's cases run: a pool of worker processes that stops at once, or inline.

Any ``concurrent.futures.Executor`` runs a sweep (a Dask Client's
``get_executor()`` too); these are rr_arm's own: the default process pool,
whose workers leave Ctrl-C to the sweep and end with their parent, and an
executor that runs each case in the calling thread.
"""

import concurrent.futures
import ctypes
import logging
import multiprocessing
import os
import signal
import threading
import time

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_WORKERS_PER_CORE, max_workers


class InlineExecutor(concurrent.futures.Executor):
    """An Executor that runs each case at once, in the calling process and thread.

    One worker with no process or thread of its own: for debugging a
    sweep, or timing what a case costs.
    """

    def submit(self, function, /, *args, **kwargs):
        future = concurrent.futures.Future()
        try:
            future.set_result(function(*args, **kwargs))
        except BaseException as e:
            future.set_exception(e)
        return future


def _start_worker(parent, drake_log_level):
    """In each worker process: leave Ctrl-C to the parent, and end when the parent does.

    Drake's messages are logged as the parent logs them (the command line
    keeps them quiet).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    logging.getLogger("drake").setLevel(drake_log_level)
    try:
        # Linux: the kernel sends SIGTERM to the worker when its parent dies.
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass

    def watch():
        # Elsewhere, and in case the parent died before prctl: poll.
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def default_executor(workers=None):
    """A process pool with one worker per core (``spawn``, which pydrake is safe with).

    The workers ignore Ctrl-C, which the sweep handles, and end when the
    process that started them does.
    """
    if workers is not None and not 1 <= workers <= max_workers():
        raise RrArmError(
            f"sweep workers: must lie in [1, {max_workers()}] ({MAX_WORKERS_PER_CORE} per core), "
            f"got {workers}"
        )
    count = workers or os.cpu_count() or 1
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=count,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(os.getpid(), logging.getLogger("drake").level),
    )
    if threading.current_thread() is threading.main_thread():
        # The workers start now, with Ctrl-C ignored: a process inherits that
        # from its first instruction (Python installs its KeyboardInterrupt
        # handler only where SIGINT is at its default), so a Ctrl-C while a
        # worker is still importing rr_arm cannot print its traceback. Each
        # submit starts one worker while none is idle.
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            for _ in range(count):
                pool.submit(os.getpid)
        finally:
            signal.signal(signal.SIGINT, previous)
    return pool


def shut_down(executor, *, wait):
    """executor.shutdown, cancelling what has not started where the executor can.

    Dask's ClientExecutor takes no ``cancel_futures``; its futures are
    cancelled by whoever submitted them.
    """
    try:
        executor.shutdown(wait=wait, cancel_futures=True)
    except TypeError:
        executor.shutdown(wait=wait)


def stop_executor(executor):
    """Cancels what has not started and ends a process pool's workers now, not after their cases.

    For an interrupted sweep: the pool cannot be used again.
    """
    # Taken first: shutdown() forgets a process pool's processes.
    processes = list((getattr(executor, "_processes", None) or {}).values())
    shut_down(executor, wait=False)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5)
