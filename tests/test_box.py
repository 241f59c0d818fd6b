"""Tests of semiflex.box: wrapping, image indices, minimum image and shear matrices."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from semiflex import Box, InputError
from semiflex.box import rotated_shear, shear_angle, shear_axes, simple_shear


@pytest.fixture
def box():
    return Box(3.0, 1.7)


def test_basic(box):
    assert box.area == pytest.approx(5.1)
    np.testing.assert_array_equal(box.lengths, [3.0, 1.7])
    assert Box.square(2.5) == Box(2.5, 2.5)
    np.testing.assert_allclose(box.shift(np.array([[1, -2], [0, 3]])), [[3.0, -3.4], [0.0, 5.1]])
    with pytest.raises(dataclasses.FrozenInstanceError):
        box.Lx = 4.0


def test_wrap_into_reference_box(box):
    rng = np.random.default_rng(0)
    x = rng.uniform(-20, 20, (5000, 2))
    w = box.wrap(x)
    assert np.all(w >= 0) and np.all(w < box.lengths)
    k = (x - w) / box.lengths
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    # wrapped points are left alone
    np.testing.assert_array_equal(box.wrap(w), w)
    # exact multiples of the box fold to 0
    np.testing.assert_array_equal(box.wrap(np.array([[3.0, 1.7], [-3.0, -3.4], [6.0, 0.0]])), 0.0)


def test_wrap_tiny_negative_stays_in_box(box):
    w = box.wrap(np.array([[-1e-18, -1e-17], [-1e-300, 0.0]]))
    assert np.all(w >= 0) and np.all(w < box.lengths)


def test_image_reconstructs_position(box):
    rng = np.random.default_rng(1)
    x = rng.uniform(-20, 20, (5000, 2))
    np.testing.assert_allclose(box.wrap(x) + box.image(x) * box.lengths, x, atol=1e-12)
    np.testing.assert_array_equal(box.image(np.array([[2.9, -0.1], [3.0, 1.7]])), [[0, -1], [1, 1]])


def test_image_consistent_with_wrap_for_tiny_negative(box):
    x = np.array([[-1e-18, 0.5]])
    np.testing.assert_allclose(box.wrap(x) + box.image(x) * box.lengths, x, atol=1e-12)


def test_minimum_image(box):
    rng = np.random.default_rng(2)
    d = rng.uniform(-10, 10, (3000, 2))
    m = box.minimum_image(d)
    assert np.all(np.abs(m) <= box.lengths / 2 + 1e-12)
    k = (d - m) / box.lengths
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    # shortest among all images (brute force over neighbours)
    shifts = np.array([[i, j] for i in range(-5, 6) for j in range(-8, 9)]) * box.lengths
    best = np.min(np.hypot(*(d[:, None, :] + shifts[None]).transpose(2, 0, 1)), axis=1)
    np.testing.assert_allclose(np.hypot(*m.T), best, atol=1e-12)
    # short vectors unchanged
    np.testing.assert_array_equal(box.minimum_image(np.array([0.3, -0.2])), [0.3, -0.2])


def test_simple_shear():
    F = simple_shear(0.3)
    np.testing.assert_array_equal(F, [[1.0, 0.3], [0.0, 1.0]])
    np.testing.assert_allclose(F @ np.array([2.0, 5.0]), [3.5, 5.0])


@pytest.mark.parametrize("director", [0.0, 0.7])
@pytest.mark.parametrize("phi", [0.0, 0.4, np.pi / 2, -1.1, np.pi])
def test_rotated_shear(phi, director):
    """φ is measured from the shear direction to the director (Fig. B.1): the shear
    direction is at lab angle director − φ, written out here by hand."""
    g = 0.05
    F = rotated_shear(g, phi, director)
    a = director - phi
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    np.testing.assert_allclose(F, R @ simple_shear(g) @ R.T, atol=1e-15)
    assert np.linalg.det(F) == pytest.approx(1.0, abs=1e-14)
    t = np.array([np.cos(a), np.sin(a)])
    n = np.array([-np.sin(a), np.cos(a)])
    np.testing.assert_allclose(F @ t, t, atol=1e-15)  # shear direction is invariant
    np.testing.assert_allclose(F @ n, n + g * t, atol=1e-15)
    st, sn = shear_axes(phi, director)
    np.testing.assert_allclose(st, t, atol=1e-15)
    np.testing.assert_allclose(sn, n, atol=1e-15)
    assert shear_angle(phi, director) == pytest.approx(a, abs=1e-15)
    if phi == np.pi / 2 and director == 0.0:  # t̂ = −e_y, m̂ = e_x (the same F as t̂ = e_y: φ ~ φ ± π)
        np.testing.assert_allclose(F, [[1.0, 0.0], [-g, 1.0]], atol=1e-15)
    if phi == 0.0 and director == 0.0:
        np.testing.assert_array_equal(F, simple_shear(g))


@pytest.mark.parametrize("director", [0.0, 0.4, -2.0])
def test_shear_angle_sign_stretches_or_compresses_the_director(director):
    """Sec. 5.3: for γ > 0, φ = +π/4 stretches the director and φ = −π/4 compresses it, by
    |F n̂|² = 1 ± γ + γ²/2 (simple shear along t̂ of a unit vector at ±π/4 from t̂)."""
    e = np.array([np.cos(director), np.sin(director)])
    for g in (1e-3, 0.1, 1.0):
        lp = np.linalg.norm(rotated_shear(g, np.pi / 4, director) @ e)
        lm = np.linalg.norm(rotated_shear(g, -np.pi / 4, director) @ e)
        assert lp ** 2 == pytest.approx(1 + g + g * g / 2, rel=1e-14)
        assert lm ** 2 == pytest.approx(1 - g + g * g / 2, rel=1e-14)
        assert lp > 1 > lm
    # the filament perpendicular to the director does the opposite
    p = np.array([-np.sin(director), np.cos(director)])
    assert np.linalg.norm(rotated_shear(0.1, np.pi / 4, director) @ p) < 1
    assert np.linalg.norm(rotated_shear(0.1, -np.pi / 4, director) @ p) > 1


def test_dict_roundtrip_and_errors():
    b = Box(4.0, 2.5)
    assert Box.from_dict(b.to_dict()) == b
    with pytest.raises(InputError, match="Lx"):
        Box.from_dict({"Lx": "4", "Ly": 2.5})  # strings are not numbers in an untrusted file
    with pytest.raises(InputError, match="Lx"):
        Box.from_dict({"Ly": 1.0})
    for bad in [(0.0, 1.0), (1.0, -1.0), (np.inf, 1.0), (np.nan, 1.0)]:
        with pytest.raises(InputError, match="box"):
            Box(*bad)
