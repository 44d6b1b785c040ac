"""Running independent tasks in spawned worker processes, and showing their progress."""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import sys
import time

from .errors import InputError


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


@contextlib.contextmanager
def progress_callback(progress, *, total, unit, desc=None):
    """The ``on_done(count, total)`` a ``progress=`` argument asks for, as a context.

    ``progress`` is what the public functions take: a callable (returned as
    it is), ``True`` (a bar on stderr with rate and ETA: tqdm's, or a plain
    counter line when tqdm is not installed), ``False`` (nothing) or
    ``None`` (a bar only when stderr is a terminal). Yields None for no
    progress; the bar counts up to ``total`` from the block's start and is
    closed when the block ends.
    """
    if callable(progress):
        yield progress
        return
    if progress is None:
        progress = sys.stderr is not None and sys.stderr.isatty()
    if progress is not True:
        if progress is not False:
            raise InputError(
                f"expected progress as True, False, None or a callable, got {progress!r}"
            )
        yield None
        return
    bar = _Bar(total, unit, desc)
    try:
        yield bar.update
    finally:
        bar.close()


class _Bar:
    """A progress bar on stderr: tqdm's when installed, else one counter line."""

    def __init__(self, total, unit, desc):
        self.unit, self.desc = unit, desc
        self.start = time.perf_counter()
        self.shown = False
        try:
            from tqdm import tqdm
        except ImportError:
            self.bar = None
        else:
            self.bar = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr)

    def update(self, count, total):
        if self.bar is not None:
            self.bar.update(count - self.bar.n)
            return
        rate = count / max(time.perf_counter() - self.start, 1e-9)
        eta = f"{(total - count) / rate:.0f} s" if rate > 0 else "?"
        head = f"{self.desc}: " if self.desc else ""
        sys.stderr.write(
            f"\r{head}{count}/{total} {self.unit}s, {rate:.2f} {self.unit}s/s, ETA {eta}"
        )
        sys.stderr.flush()
        self.shown = True

    def close(self):
        if self.bar is not None:
            self.bar.close()
        elif self.shown:
            sys.stderr.write("\n")
