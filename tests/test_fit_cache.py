"""servo_env.atlas.fit_cache: a kept fit is the fit, bit for bit, and a bad file is a miss."""

from __future__ import annotations

import numpy as np
import pytest

from servo_env.atlas import fit_cache, interpolant
from servo_env.atlas.interpolant import TensorSpline

# A 3-axis, 5-field fit just over the size that is kept (MIN_BYTES).
POINTS = [np.linspace(0.0, 1.0, 21), np.linspace(-1.0, 2.0, 20), np.geomspace(0.1, 3.0, 16)]
DEGREES = (3, 3, 2)


def _values(seed=0):
    g = np.meshgrid(*POINTS, indexing="ij")
    rng = np.random.default_rng(seed)
    v = np.stack([np.sin(3 * g[0] + k) * g[1] + g[2] ** 2 for k in range(5)], axis=-1)
    return v + 1e-3 * rng.standard_normal(v.shape)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setattr(fit_cache, "DIR", tmp_path / "__pycache__")
    return tmp_path / "__pycache__"


def _same(a: TensorSpline, b: TensorSpline):
    assert a.degrees == b.degrees
    assert all(np.array_equal(s, t) for s, t in zip(a.knots, b.knots, strict=True))
    assert np.array_equal(a.coefficients, b.coefficients)
    # numpy's reductions follow the strides: the kept array has the fit's own layout
    assert a.coefficients.strides == b.coefficients.strides


def _no_fit(*args):
    raise AssertionError("refitted although the cache holds the fit")


def test_a_hit_is_the_fit_bit_for_bit_without_refitting(cache, monkeypatch):
    v = _values()
    assert v.nbytes >= fit_cache.MIN_BYTES
    first = TensorSpline.fit(POINTS, v, DEGREES)
    assert len(list(cache.glob("spline-*.npz"))) == 1
    monkeypatch.setattr(interpolant, "_fit_axes", _no_fit)
    second = TensorSpline.fit(POINTS, v, DEGREES)
    _same(first, second)
    x = np.random.default_rng(1).uniform([0, -1, 0.1], [1, 2, 3], (50, 3))
    assert np.array_equal(first(x), second(x))


def test_other_values_or_degrees_are_a_miss(cache):
    v = _values()
    TensorSpline.fit(POINTS, v, DEGREES)
    w = v.copy()
    w[3, 4, 5, 1] = np.nextafter(w[3, 4, 5, 1], np.inf)  # one ulp
    assert fit_cache.key(POINTS, w, DEGREES) != fit_cache.key(POINTS, v, DEGREES)
    assert fit_cache.key(POINTS, v, (3, 3, 3)) != fit_cache.key(POINTS, v, DEGREES)
    moved = TensorSpline.fit(POINTS, w, DEGREES)
    assert len(list(cache.glob("spline-*.npz"))) == 2
    assert not np.array_equal(moved.coefficients, TensorSpline.fit(POINTS, v, DEGREES).coefficients)


@pytest.mark.parametrize("damage", ["truncate", "flip", "shape"])
def test_a_damaged_file_is_refitted_and_rewritten(cache, damage):
    v = _values()
    fresh = TensorSpline.fit(POINTS, v, DEGREES)
    (path,) = cache.glob("spline-*.npz")
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "flip":  # one bit inside the coefficients: the member's CRC fails
        i = len(data) // 2
        path.write_bytes(data[:i] + bytes([data[i] ^ 1]) + data[i + 1 :])
    else:  # whole, but the arrays of another spline
        knots, c, ks = interpolant._fit_axes(POINTS[:2], v[:, :, 0], DEGREES[:2])
        with open(path, "wb") as fh:
            np.savez(fh, coefficients=c, degrees=np.asarray(ks), knots_0=knots[0], knots_1=knots[1])
    again = TensorSpline.fit(POINTS, v, DEGREES)
    _same(fresh, again)
    assert fit_cache._read(path, 3, 5) is not None  # rewritten whole


def test_small_fits_and_unwritable_folders_keep_nothing(cache, tmp_path, monkeypatch):
    small = _values()[:, :, :4]
    assert small.nbytes < fit_cache.MIN_BYTES
    TensorSpline.fit([*POINTS[:2], POINTS[2][:4]], small, DEGREES)
    assert not cache.exists()
    # a folder that cannot be made, even by root: its parent is a file
    (tmp_path / "file").write_text("not a folder")
    monkeypatch.setattr(fit_cache, "DIR", tmp_path / "file" / "__pycache__")
    s = TensorSpline.fit(POINTS, _values(), DEGREES)
    _, c, ks = interpolant._fit_axes(POINTS, _values(), DEGREES)
    assert np.array_equal(s.coefficients, c)
    assert s.degrees == ks
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_at_most_keep_files(cache, monkeypatch):
    monkeypatch.setattr(fit_cache, "KEEP", 2)
    for seed in range(4):
        TensorSpline.fit(POINTS, _values(seed), DEGREES)
    assert len(list(cache.glob("spline-*.npz"))) == 2
