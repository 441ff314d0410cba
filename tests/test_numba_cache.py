"""numba's cache is dropped when any source it was compiled from changes.

numba checks only a function's own file: the integrator inlines ``equations.py``, so an
edit there alone kept the old machine code (seen while fixing the vacuum floor: the
edited kernel gave the old results until the cache files were removed by hand).
"""

from __future__ import annotations

from servo_env.common import numba_cache


def _tree(tmp_path):
    pkg = tmp_path / "model"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "equations.py").write_text("A = 1\n")
    (pkg / "integrator.py").write_text("from .equations import A\n")
    return pkg


def _cache(pkg):
    for name in ("integrator.f-1.py311.nbi", "integrator.f-1.py311.0.nbc"):
        (pkg / "__pycache__" / name).write_bytes(b"x")


def _left(pkg):
    return sorted(p.name for p in (pkg / "__pycache__").glob("*.nb?"))


def test_an_edit_of_an_inlined_module_drops_the_cache(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _tree(tmp_path)
    _cache(pkg)
    assert len(numba_cache.refresh(tmp_path, ("model",))) == 2  # no stamp: provenance unknown
    _cache(pkg)
    assert numba_cache.refresh(tmp_path, ("model",)) == []  # same sources: kept
    assert len(_left(pkg)) == 2
    (pkg / "equations.py").write_text("A = 2\n")  # integrator.py untouched
    assert len(numba_cache.refresh(tmp_path, ("model",))) == 2
    assert _left(pkg) == []
    (pkg / "new.py").write_text("")  # a new module changes the sources too
    _cache(pkg)
    assert len(numba_cache.refresh(tmp_path, ("model",))) == 2


def test_a_fresh_tree_gets_its_stamp_and_keeps_what_numba_writes_next(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = tmp_path / "model"
    pkg.mkdir()
    (pkg / "equations.py").write_text("A = 1\n")
    assert numba_cache.refresh(tmp_path, ("model",)) == []
    _cache(pkg)  # numba compiles and caches
    assert numba_cache.refresh(tmp_path, ("model",)) == []
    assert len(_left(pkg)) == 2


def test_a_cache_kept_elsewhere_is_not_touched(tmp_path, monkeypatch):
    pkg = _tree(tmp_path)
    _cache(pkg)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert numba_cache.refresh(tmp_path, ("model",)) == []
    assert len(_left(pkg)) == 2


def test_the_real_packages_are_stamped_with_their_sources():
    for pkg in numba_cache.COMPILED:
        stamp = numba_cache.ROOT / pkg / "__pycache__" / numba_cache.STAMP
        if stamp.exists():  # a read-only install keeps its cache elsewhere
            assert stamp.read_text().strip() == numba_cache.sources_hash()
