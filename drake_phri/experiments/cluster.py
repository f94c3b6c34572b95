"""Where joblib runs the seed sweep's and reproduce's jobs: local processes, or a Dask or
Ray cluster (docs/cluster.md).

  backend None / "loky" / "multiprocessing" / "threading": joblib's local backends;
  backend "dask": a dask.distributed Client of the scheduler at `address`
    ("tcp://host:8786"), or, without an address, of a LocalCluster of n_jobs worker
    processes started here and closed on exit;
  backend "ray": ray.init(address=address) ("auto", "ray://host:10001", "host:6379"), or,
    without an address, a local Ray instance of n_jobs CPUs started here and shut down on
    exit; joblib's "ray" backend (ray.util.joblib) is registered.

The Dask and Ray packages are the optional extra `pip install -e '.[cluster]'`. Every job
gets picklable inputs and builds its own Drake objects, so the results do not depend on
where it runs (tests/experiments/test_cluster.py checks they equal loky's).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

LOCAL = ("loky", "multiprocessing", "threading")
CLUSTER = ("dask", "ray")
BACKENDS = LOCAL + CLUSTER


class ClusterError(ValueError):
    """The backend or address cannot be used; the message says why."""


def check_backend(backend: str | None, address: str | None) -> None:
    """ClusterError for an unknown backend, or an address without a cluster backend."""
    if backend is not None and backend not in BACKENDS:
        raise ClusterError(f"--backend '{backend}' is not one of {', '.join(BACKENDS)}")
    if address is not None and backend not in CLUSTER:
        raise ClusterError("--address needs --backend dask or --backend ray")


def _import(backend: str):
    try:
        if backend == "dask":
            import distributed

            return distributed
        import ray

        return ray
    except ImportError:
        raise ClusterError(
            f"--backend {backend} needs the optional extra: pip install -e '.[cluster]'"
        ) from None


@contextlib.contextmanager
def joblib_backend(backend: str | None, address: str | None = None,
                   n_jobs: int = 2) -> Iterator[None]:
    """A context in which joblib.Parallel runs on `backend` (module docstring)."""
    from joblib import parallel_config

    check_backend(backend, address)
    if backend is None:
        yield
        return
    if backend in LOCAL:
        with parallel_config(backend=backend):
            yield
        return
    workers = max(1, int(n_jobs)) if n_jobs and n_jobs > 0 else None
    if backend == "dask":
        distributed = _import("dask")
        with contextlib.ExitStack() as stack:
            if address is None:
                cluster = stack.enter_context(distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None))
                stack.enter_context(distributed.Client(cluster))
            else:
                try:
                    stack.enter_context(distributed.Client(address, timeout=30))
                except OSError as err:
                    raise ClusterError(f"--address {address}: no Dask scheduler ({err})") from None
            with parallel_config(backend="dask", wait_for_workers_timeout=60):
                yield
        return
    ray = _import("ray")
    from ray.util.joblib import register_ray

    started = not ray.is_initialized()
    if started:
        try:
            if address is None:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise ClusterError(f"--address {address}: no Ray cluster ({err})") from None
    register_ray()
    try:
        with parallel_config(backend="ray"):
            yield
    finally:
        if started:
            ray.shutdown()
