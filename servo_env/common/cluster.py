"""Ray as the engine for work beyond one process: any module-level function's calls as tasks.

Ray is optional (``pip install 'servo-tune[cluster]'``).  Without it everything
else works as before, and the Ray paths raise :class:`ImportError` with the
install command.  ``ray.init()`` starts a local Ray when no address is given;
``address=`` joins an existing cluster (``ray start --head`` on one machine,
``ray start --address HEAD:6379`` on the others).

Users: the atlas build (``servo_env.atlas.build``: one task a chunk of conditions, the
same bits as the serial build, ``tests/test_cluster.py``) and the training sweeps
(``agents.learning.sweep``, through Ray Tune).
"""

from __future__ import annotations

INSTALL_HINT = (
    "Ray is not installed: pip install 'servo-tune[cluster]' "
    "(or pip install 'ray[tune]>=2.9' optuna)"
)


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


def map_tasks(fn, jobs, *, address=None, on_done=None) -> list:
    """``[fn(*args) for args in jobs]``, each call a Ray task of one CPU, results in job order.

    ``fn`` must be a module-level function (Ray pickles it by reference); ``on_done(i)``
    is called as each job ``i`` finishes.
    """
    ray = init(address)
    task = ray.remote(num_cpus=1)(fn)
    refs = [task.remote(*args) for args in jobs]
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
