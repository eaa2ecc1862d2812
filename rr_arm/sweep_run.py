"""Running a sweep's cases on an executor, each row handed on as its case finishes.

Any ``concurrent.futures.Executor`` runs them (rr_arm.executors has the
default process pool; a Dask Client's ``get_executor()`` works unchanged). An
interruption (Ctrl-C, an exception from whoever takes the rows) cancels what
has not started and ends a pool that the run started itself at once.
"""

import concurrent.futures
import concurrent.futures.process

from rr_arm.errors import RrArmError
from rr_arm.executors import default_executor, shut_down, stop_executor


def run_cases(run_case, base_text, pending, *, executor, finished):
    """Runs ``run_case(base_text, case)`` for each pending case; hands on each row as it finishes.

    Args:
        run_case: runs one case and returns its row; a function that a
            process pool can send to its workers.
        base_text: the base scenario as YAML, passed to each case.
        pending: (case number, case id, case) of each case to run.
        executor: a concurrent.futures.Executor, or None for default_executor(),
            which is shut down when the cases are done.
        finished: called with (case number, case id, case, row) as each
            case finishes, in the order they finish.

    Raises:
        RrArmError: the worker processes could not start or died.
    """
    owned = executor is None
    executor = executor or default_executor()
    futures = {}
    try:
        for number, key, case in pending:
            futures[executor.submit(run_case, base_text, case)] = (number, key, case)
        for future in concurrent.futures.as_completed(futures):
            finished(*futures[future], future.result())
    except concurrent.futures.process.BrokenProcessPool:
        raise RrArmError(
            "sweep: the worker processes could not start or died; in a script, call "
            'sweep() under `if __name__ == "__main__":` (the workers import the script)'
        ) from None
    except BaseException:
        # Ctrl-C and the like: stop at once, keeping the rows handed on so far.
        for future in futures:
            future.cancel()
        if owned:
            stop_executor(executor)
        raise
    if owned:
        shut_down(executor, wait=True)
