"""Ray as the engine for work beyond one process: atlas chunks as tasks.

Ray is optional (``pip install 'servo-tune[cluster]'``).  Without it everything
else works as before, and the Ray paths raise :class:`ImportError` with the
install command.  ``ray.init()`` starts a local Ray when no address is given;
``address=`` joins an existing cluster (``ray start --head`` on one machine,
``ray start --address HEAD:6379`` on the others).

Each task computes one chunk of conditions with one numba thread: every tuning of
them (``atlas.compute_conditions``) or the conventional reference on its own grid
(``atlas.compute_reference``), so Ray's CPU count is the parallelism.  A plant's
result does not depend on its batch nor on the thread count, so the assembled atlas
is the same bits as the serial build (``tests/test_cluster.py``).
"""

from __future__ import annotations

INSTALL_HINT = ("Ray is not installed: pip install 'servo-tune[cluster]' "
                "(or pip install 'ray[tune]>=2.9' optuna)")


def require_ray():
    """Import and return ``ray``, or raise ``ImportError`` saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise ImportError(INSTALL_HINT) from e
    return ray


def init(address: str | None = None, num_cpus: int | None = None):
    """Connect to Ray (already connected: reuse; ``address``: that cluster; else local)."""
    ray = require_ray()
    if not ray.is_initialized():
        kw = {"address": address} if address else {"num_cpus": num_cpus}
        ray.init(include_dashboard=False, log_to_driver=False, **kw)
    return ray


def _chunk_task(kind, cs, grid, base, model, method):
    import numba

    from servo_env.atlas.query import compute_job

    # One thread per task: Ray's CPUs are the parallelism (the bits do not depend on it).
    numba.set_num_threads(1)
    return compute_job(kind, cs, grid, base, model, method)


def map_chunks(jobs, grid, base, model, method, *, address=None, on_done=None):
    """Every job ``(kind, conditions)`` as a Ray task (``atlas.compute_job``), results in
    job order.  ``on_done(i)`` is called with each finished job's index."""
    ray = init(address)
    task = ray.remote(num_cpus=1)(_chunk_task)
    refs = [task.remote(kind, cs, grid, base, model, method) for kind, cs in jobs]
    index = {r: i for i, r in enumerate(refs)}
    out = [None] * len(refs)
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for r in done:
            out[index[r]] = ray.get(r)
            if on_done is not None:
                on_done(index[r])
    return out
