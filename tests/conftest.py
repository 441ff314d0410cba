"""Shared fixtures (the atlas) and the Hypothesis profiles.

**Hypothesis profiles**: CI cannot go red by chance.

``default`` (what ``make test`` and CI run) is derandomised: every run draws the same
examples (Hypothesis derives them from each test's own source), and no example
database is read or written, so a fresh clone and a developer's checkout test the
same cases.  ``explore`` draws new random examples each run, for hunting
counterexamples by hand: ``pytest --hypothesis-profile=explore``.
"""

import pytest
from hypothesis import settings

from servo_env.atlas.atlas import Atlas, default_path
from servo_env.atlas.build import compute
from servo_env.atlas.grid import QUICK_GRID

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
