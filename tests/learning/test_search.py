"""The action search's coordinates: the paper's box over a, or the pivot-about-the-partner
coordinates v = [x_dot, z_dot - L theta_dot, theta_dot] (search.py)."""

import numpy as np
import pytest

from drake_phri.learning.search import SearchSettings, minimise_over_actions, search_coordinates

XI = np.array([0.1, 0.1, 0.2])


def _quadratic(target, weights):
    """f(a) = sum_j w_j (a_j - target_j)^2 and its gradient, for a (K, 3)."""
    target, weights = np.asarray(target, float), np.asarray(weights, float)

    def fg(a):
        a = np.atleast_2d(a)
        e = a - target
        return np.sum(weights * e * e, axis=1), 2.0 * weights * e

    return fg


def test_default_coordinates_are_the_action_box():
    B, xi_v = search_coordinates(XI)
    np.testing.assert_array_equal(B, np.eye(3))
    np.testing.assert_array_equal(xi_v, XI)
    # an interior minimum is found in the paper's coordinates
    a, _ = minimise_over_actions(_quadratic([0.03, -0.05, 0.1], [1, 1, 1]), XI)
    np.testing.assert_allclose(a, [0.03, -0.05, 0.1], atol=2e-3)


def test_pivot_coordinates_written_out():
    B, xi_v = search_coordinates(XI, pivot_arm=1.0, deviation_fraction=0.2)
    v = np.array([0.01, -0.015, 0.05])
    # a = [x_dot, z_dot, theta_dot] with z_dot = (z_dot - L theta_dot) + L theta_dot
    np.testing.assert_allclose(B @ v, [0.01, -0.015 + 1.0 * 0.05, 0.05])
    np.testing.assert_allclose(xi_v, [0.02, 0.02, 0.08])
    # every corner of the v box maps inside +-xi
    corners = np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * xi_v
    assert np.all(np.abs(corners @ B.T) <= XI + 1e-12)
    with pytest.raises(ValueError, match="deviation_fraction"):
        search_coordinates(XI, 1.0, 1.0)
    with pytest.raises(ValueError, match="pivot_arm"):
        search_coordinates(XI, -1.0, 0.5)


def test_pivot_family_search_matches_a_brute_force_line():
    """f = 0: the search stays on z_dot = L theta_dot, x_dot = 0 and finds the best point
    of that line (checked on a fine grid of theta_dot), although f's unconstrained minimum
    lies off the line."""
    L = 0.8
    fg = _quadratic([0.05, 0.02, 0.09], [1.0, 3.0, 0.5])
    s = SearchSettings(pivot_arm=L, deviation_fraction=0.0)
    a, val = minimise_over_actions(fg, XI, s, previous=np.array([0.09, -0.09, 0.1]))
    assert a[0] == 0.0 and a[1] == pytest.approx(L * a[2], abs=1e-15)
    th = np.linspace(-XI[1] / L, XI[1] / L, 20001)
    line = np.stack([np.zeros_like(th), L * th, th], axis=1)
    best = fg(line)[0].min()
    assert val == pytest.approx(fg(a)[0][0])
    assert val <= best + 1e-6
    assert np.all(np.abs(a) < XI)


def test_deviation_search_matches_a_brute_force_box():
    fg = _quadratic([-0.07, 0.06, -0.15], [1.0, 1.0, 1.0])
    s = SearchSettings(pivot_arm=1.0, deviation_fraction=0.25)
    a, val = minimise_over_actions(fg, XI, s)
    B, xi_v = search_coordinates(XI, 1.0, 0.25)
    g = [np.linspace(-x, x, 61) for x in xi_v]
    V = np.stack([m.ravel() for m in np.meshgrid(*g, indexing="ij")], axis=1)
    best = fg(V @ B.T)[0].min()  # the minimum lies on the box's edge: tanh only nears it
    assert val <= best * (1 + 1e-3)
    v = np.linalg.solve(B, a)
    assert np.all(np.abs(v) < xi_v)


def test_pivot_line_hold_pulls_back_onto_the_line_it_latched():
    """h = [g (x0 - x), g (z0 - L theta0 + L theta - z), 0]: zero on the line through the
    first state (any pitch: z - L theta is the line's invariant), a pull back off it."""
    from drake_phri.learning.search import PivotLineHold

    hold = PivotLineHold(pivot_arm=1.2, gain=0.8)
    s0 = np.array([0.8, 0.95, 0.01, 0.0, 0.5, 0.0, 7.0])
    np.testing.assert_allclose(hold(s0), 0.0, atol=1e-15)
    on_line = s0.copy()
    on_line[2], on_line[1] = 0.05, 0.95 + 1.2 * 0.04  # turned about the partner's grip
    np.testing.assert_allclose(hold(on_line), 0.0, atol=1e-12)
    off = on_line.copy()
    off[0] += 0.01  # 1 cm forward, 2 cm above the line
    off[1] += 0.02
    np.testing.assert_allclose(hold(off), [-0.008, -0.016, 0.0], atol=1e-12)
    hold.reset()
    np.testing.assert_allclose(hold(off), 0.0, atol=1e-15)  # latched anew
    np.testing.assert_array_equal(PivotLineHold(1.0, 0.0)(off), 0.0)
    with pytest.raises(ValueError, match="pivot_arm"):
        PivotLineHold(0.0, 1.0)
    with pytest.raises(ValueError, match="hold_gain"):
        PivotLineHold(1.0, float("nan"))
