"""Running independent tasks in spawned worker processes (one place, one way)."""

from __future__ import annotations

import concurrent.futures
import multiprocessing


def map_in_processes(func, tasks, n_jobs, *, on_done=None):
    """``[func(*task) for task in tasks]``, in ``n_jobs`` spawned processes when above 1.

    Spawned, not forked: the workers start clean of the caller's threads
    (BLAS, Open3D). ``on_done(count, total)`` is called as each task ends; a
    task's exception is raised here, never lost.
    """
    tasks = list(tasks)
    results = [None] * len(tasks)
    if n_jobs == 1 or len(tasks) < 2:
        for i, task in enumerate(tasks):
            results[i] = func(*task)
            if on_done:
                on_done(i + 1, len(tasks))
        return results
    context = multiprocessing.get_context("spawn")
    workers = min(int(n_jobs), len(tasks))
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = {pool.submit(func, *task): i for i, task in enumerate(tasks)}
        for count, future in enumerate(concurrent.futures.as_completed(futures), start=1):
            results[futures[future]] = future.result()
            if on_done:
                on_done(count, len(tasks))
    return results
