"""Shared fixtures (the atlas, where the tools write), and the Hypothesis profiles.

**Nothing outside pytest's temporary folders**: Stable-Baselines3's loggers
(``SB3_LOGDIR``, else a ``SB3-date`` folder in the system's temp directory), Ray's
session folders (``RAY_TMPDIR``, else ``/tmp/ray``; a short ``/tmp/ray-*`` folder of the session's,
deleted at its end, since Ray's socket paths must be short) and Ray's auth token
(``RAY_AUTH_TOKEN_PATH``, else ``~/.ray/auth_token``) are pointed into the session's
temporary folder, which pytest deletes at the end (``tmp_path_retention_policy``).

**Hypothesis profiles**: CI cannot go red by chance.

``default`` (what ``make test`` and CI run) is derandomised: every run draws the same
examples (Hypothesis derives them from each test's own source), and no example
database is read or written, so a fresh clone and a developer's checkout test the
same cases.  ``explore`` draws new random examples each run, for hunting
counterexamples by hand: ``pytest --hypothesis-profile=explore``.
"""

import json
import os
import secrets
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

from servo_env.atlas.atlas import Atlas, default_path
from servo_env.atlas.build import compute
from servo_env.atlas.grid import QUICK_GRID


def pytest_sessionstart(session):
    """numba's kernels compiled once here, before xdist's workers start, when the cache is cold.

    Otherwise each worker (and each subprocess a test starts) compiles them all itself:
    ``tests/numba_warmup.py``.
    """
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    from servo_env.common import numba_cache

    numba_cache.refresh_once()
    if not any((numba_cache.ROOT / "model" / "__pycache__").glob("integrator.*.nbi")):
        from numba_warmup import warm_up

        warm_up()


# Each test's last measured seconds (setup, call and teardown), pytest-split's format.
DURATIONS = Path(__file__).with_name(".test_durations")


def pytest_addoption(parser):
    parser.addoption(
        "--store-durations",
        action="store_true",
        help=f"write each test's seconds into {DURATIONS.name}, the order make test starts them in",
    )


def pytest_collection_modifyitems(config, items):
    """The longest modules first, by :data:`DURATIONS` (a module's seconds: its tests'
    sum); unknown ones after, those with a ``slow`` test first.

    ``make test`` runs ``-n 2 --dist worksteal``: each worker takes half of this order and
    runs it from the front, and a worker that runs dry takes the back half of the other's
    queue.  Longest first (LPT scheduling), both workers end on short modules; a long one
    collected late would run alone at the end while the other worker idles.

    A module's tests stay together, in pytest's own order: pytest tears a module's
    ``scope="module"`` fixtures (a trained run, a built dataset) down as soon as the next
    test is another module's, and tests of several modules interleaved by their own
    seconds would build them again at each return (ten times for some).
    """
    known = json.loads(DURATIONS.read_text()) if DURATIONS.is_file() else {}
    seconds: dict[str, float] = {}
    slow: set[str] = set()
    for it in items:
        module = it.nodeid.split("::")[0]
        seconds[module] = seconds.get(module, 0.0) + known.get(it.nodeid, 0.0)
        if it.get_closest_marker("slow") is not None:
            slow.add(module)

    def order(it):
        module = it.nodeid.split("::")[0]
        return -seconds[module], module not in slow, module

    items.sort(key=order)  # stable: each module's tests in their collected order


_seconds: dict[str, float] = {}


def pytest_runtest_logreport(report):
    if report.when in ("setup", "call", "teardown"):
        _seconds[report.nodeid] = _seconds.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session):
    """``--store-durations``: the session's seconds per test (xdist's workers report theirs
    to the main process, which writes them), merged into :data:`DURATIONS`."""
    config = session.config
    if not config.getoption("store_durations") or hasattr(config, "workerinput"):
        return
    known = json.loads(DURATIONS.read_text()) if DURATIONS.is_file() else {}
    known.update({k: round(v, 2) for k, v in _seconds.items()})
    root = Path(config.rootpath)
    known = {k: v for k, v in known.items() if (root / k.split("::")[0]).is_file()}
    DURATIONS.write_text(json.dumps(dict(sorted(known.items())), indent=1) + "\n")


settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("default")


@pytest.fixture(scope="session")
def atlas_path(tmp_path_factory):
    """The shipped atlas if it exists, else a quick one computed once for the session."""
    p = default_path()
    if p.exists():
        return str(p)
    out = tmp_path_factory.mktemp("atlas") / "atlas_quick.npz"
    compute(QUICK_GRID, progress=False).save(out)
    return str(out)


@pytest.fixture(scope="session")
def atlas(atlas_path):
    """The atlas the environment tests score with (the shipped one)."""
    return Atlas.load(atlas_path)


@pytest.fixture(scope="session", autouse=True)
def _tools_write_into_the_session_folder(tmp_path_factory):
    """SB3's logs, Ray's sessions and Ray's token inside pytest's temporary folder (the
    environment variables reach the subprocesses the tests start too)."""
    base = tmp_path_factory.mktemp("tools")
    # Ray's sockets live below RAY_TMPDIR, and a Unix socket's path may hold 107 bytes:
    # an xdist worker's basetemp is too deep for it, so Ray gets a short folder of its own.
    ray = Path(tempfile.mkdtemp(prefix="ray-"))
    saved = {k: os.environ.get(k) for k in ("SB3_LOGDIR", "RAY_TMPDIR", "RAY_AUTH_TOKEN_PATH")}
    os.environ["SB3_LOGDIR"] = str(base / "sb3")
    os.environ["RAY_TMPDIR"] = str(ray)
    # Ray creates a token only at its default path: the throwaway local cluster's own.
    token = base / "ray_auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
    yield
    shutil.rmtree(ray, ignore_errors=True)
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="session")
def ray_local(_tools_write_into_the_session_folder):
    """One local Ray of two CPUs for the session's Ray tests, shut down at the session's end.

    A Ray session's daemons and prestarted workers cost some seconds of CPU to start and
    next to nothing while idle: the tests that need Ray share one per xdist worker.
    """
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()
