"""Hypothesis profiles: CI cannot go red by chance.

``default`` (what ``make test`` and CI run) is derandomised: every run draws the same
examples (Hypothesis derives them from each test's own source), and no example
database is read or written, so a fresh clone and a developer's checkout test the
same cases.  ``explore`` draws new random examples each run, for hunting
counterexamples by hand: ``pytest --hypothesis-profile=explore``.
"""

from hypothesis import settings

settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("default")
