"""Many drives at once: a process pool on this machine, or a Dask cluster.

Each file is its own drive (:func:`~can_mass.services.replay.replay_one_file`), so the
files are independent tasks and the results are the same, bit for bit, however they are
spread: ``jobs=1`` runs them here one after the other, ``jobs=N`` in N worker processes
(started by *forkserver* or *spawn*, never *fork*: a forked worker would inherit the
parent's threads and locks), ``dask`` on dask.distributed: ``"local"`` starts a
LocalCluster on 127.0.0.1 (no dashboard) for the run and shuts it down after it, an address
(``tcp://host:8786``) uses a scheduler that is already running.

Every worker keeps BLAS single-threaded (:mod:`can_mass._blas`): the variables are set in
this process before the workers start, and they inherit them.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from can_mass._blas import limit_blas_threads
from can_mass.core.node import NodeOptions
from can_mass.core.pipeline import PipelineConfig
from can_mass.errors import ConfigError
from can_mass.services.replay import FileResult, replay_one_file


def run_files(
    paths: Sequence[str],
    config: PipelineConfig,
    jobs: int = 1,
    dask: str | None = None,
    streaming: bool = False,
    on_result: Callable[[FileResult], None] | None = None,
    options: NodeOptions | None = None,
) -> list[FileResult]:
    """Replay each of ``paths`` as its own drive; results in the order of ``paths``.

    ``options`` are the node's (command key, plausibility limits), the same in every worker.
    """
    if jobs < 1:
        raise ConfigError(f"--jobs {jobs} must be >= 1")
    limit_blas_threads()
    if dask is not None:
        return _on_dask(paths, config, dask, jobs, streaming, on_result, options)
    if jobs == 1 or len(paths) <= 1:
        out = []
        for path in paths:
            result = replay_one_file(path, config, streaming, options)
            if on_result is not None:
                on_result(result)
            out.append(result)
        return out
    return _on_pool(paths, config, jobs, streaming, on_result, options)


def _context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" not in methods:
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    # The server imports the replay engine once (numpy, scipy, python-can, cantools: most of a
    # worker's start-up) and every worker forks from it, instead of importing it again each.
    context.set_forkserver_preload(["can_mass.services.replay"])
    return context


def _on_pool(
    paths: Sequence[str],
    config: PipelineConfig,
    jobs: int,
    streaming: bool,
    on_result: Callable[[FileResult], None] | None,
    options: NodeOptions | None,
) -> list[FileResult]:
    results: list[FileResult | None] = [None] * len(paths)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=_context()) as pool:
        futures = {
            pool.submit(replay_one_file, path, config, streaming, options): i
            for i, path in enumerate(paths)
        }
        for future in as_completed(futures):
            result = future.result()
            results[futures[future]] = result
            if on_result is not None:
                on_result(result)
    return [r for r in results if r is not None]


def _on_dask(
    paths: Sequence[str],
    config: PipelineConfig,
    address: str,
    jobs: int,
    streaming: bool,
    on_result: Callable[[FileResult], None] | None,
    options: NodeOptions | None,
) -> list[FileResult]:
    try:
        from distributed import Client, LocalCluster, as_completed  # noqa: PLC0415
    except ImportError as err:
        raise ConfigError("--dask needs dask.distributed: pip install 'can-mass[dask]'") from err
    cluster: Any = None
    if address == "local":
        cluster = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=40,
        )
    try:
        with Client(cluster if cluster is not None else address, timeout="30s") as client:
            futures = client.map(
                replay_one_file,
                list(paths),
                config=config,
                streaming=streaming,
                options=options,
                pure=False,
            )
            index = {f.key: i for i, f in enumerate(futures)}
            results: list[FileResult | None] = [None] * len(paths)
            for future in as_completed(futures):
                result = future.result()
                results[index[future.key]] = result
                if on_result is not None:
                    on_result(result)
    except OSError as err:
        raise ConfigError(f"--dask {address}: cannot reach the scheduler: {err}") from err
    finally:
        if cluster is not None:
            cluster.close()
    return [r for r in results if r is not None]
