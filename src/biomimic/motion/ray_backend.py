"""Jobs as Ray tasks, on a local instance or a cluster: what `biomimic retarget --backend ray`
runs its per-clip jobs on.

Ray rather than a hand-made scheduler: it places tasks on free CPUs across nodes, and it
reports a worker or node that died as an error of that task, which the caller turns into that
job's failure. The jobs read and write by path, so every node needs the same folders at the
same paths (a shared filesystem).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from biomimic.errors import ConfigError


def _ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("the Ray backend needs Ray: pip install 'biomimic[ray]' (or --backend processes)") from None
    return ray


def run_on_ray(
    fn: Callable, jobs: list[tuple], workers: int, address: str | None, env_vars: dict[str, str]
) -> Iterator[tuple[tuple, object]]:
    """`(job, fn(*job))` for each job as it finishes, one CPU per task; where the worker or its
    node died (twice: a task is run once more), the exception stands for the result. A local
    instance of `workers` CPUs is started (and stopped) here unless `address` names a cluster
    or Ray is already initialised."""
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        runtime_env = {"env_vars": env_vars}
        if address:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False, runtime_env=runtime_env)
    try:
        task = ray.remote(num_cpus=1, max_retries=1)(fn)
        pending = {task.remote(*job): job for job in jobs}
        while pending:
            [done], _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(done)
            try:
                yield job, ray.get(done)
            except ray.exceptions.RayError as exc:
                yield job, exc
    finally:
        if started:
            ray.shutdown()
