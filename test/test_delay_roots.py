"""Spectral root finder: Chebyshev tools, a DDE with known roots, and the tyre's D(lambda)."""

import numpy as np
import pytest
from scipy.special import lambertw

from shimmy_ros.models import create_model
from shimmy_ros.numerics.delay_roots import (
    chebyshev_differentiation_matrix,
    chebyshev_points,
    clenshaw_curtis_weights,
    newton_refine,
    rightmost_roots,
    sort_rightmost_last_axis,
)


def test_chebyshev_tools_are_exact_for_polynomials():
    n = 12
    x = chebyshev_points(n)
    d = chebyshev_differentiation_matrix(n)
    w = clenshaw_curtis_weights(n)
    assert x[0] == 1.0 and x[-1] == -1.0
    p = 3 * x**7 - x**4 + 2 * x - 5
    assert np.allclose(d @ p, 21 * x**6 - 4 * x**3 + 2, atol=1e-10)
    assert w @ p == pytest.approx(-2.0 / 5.0 - 10.0, rel=1e-13)  # int_-1^1 of p
    assert clenshaw_curtis_weights(13) @ np.exp(chebyshev_points(13)) == pytest.approx(
        np.e - 1 / np.e, rel=1e-12
    )


def generator_matrix(n, gain, tau):
    """Chebyshev collocation of x'(t) = -gain x(t - tau): states x(t + theta), theta in [-tau, 0]."""
    d = chebyshev_differentiation_matrix(n) * (2.0 / tau)  # theta = tau (xi - 1) / 2, node 0 is theta = 0
    gain = np.asarray(gain, dtype=float)
    mat = np.broadcast_to(d, gain.shape + d.shape).copy()
    mat[..., 0, :] = 0.0
    mat[..., 0, -1] = -gain  # x'(t) = -gain x(t - tau), node n is theta = -tau
    return mat


def test_rightmost_roots_of_a_dde_with_known_roots():
    """For x' = -g x(t - 1) the roots are lambda = W_k(-g) (Lambert W branches)."""
    gains = np.array([0.5, 1.0, 1.5])
    roots, used = rightmost_roots(
        lambda n: generator_matrix(n, gains, 1.0),
        lambda lam: lam + gains[:, None] * np.exp(-lam),
        delay=1.0,
        count=4,
    )
    for g, r in zip(gains, roots, strict=True):
        exact = np.array([lambertw(-g, k) for k in (0, -1, 1, 2, -2)])
        exact = sort_rightmost_last_axis(exact)[:4]
        assert np.allclose(r, exact, atol=1e-10)
    assert np.all(used > 0)  # every point converged


def test_newton_refine_reports_failure_for_a_wandering_start():
    f = lambda lam: lam**2 + 1.0  # noqa: E731
    lam, ok = newton_refine(f, np.array([0.01 + 0.99j, 5.0 + 0.0j, np.nan]))
    assert lam[0] == pytest.approx(1j, abs=1e-12) and ok[0]
    assert not ok[1]  # a real start cannot reach +-i
    assert not ok[2]


def test_tyre_roots_are_exact_and_stable_under_refinement():
    model = create_model("delayed_tyre", "beregi_table1", {"caster_length": 0.2, "towing_speed": 0.1})
    roots, used = model.characteristic_roots_with_resolution(6)
    d = model.characteristic_function(roots)
    assert np.all(np.abs(d) < 1e-10 * np.abs(model._ja * roots**2))
    # the same roots come out when the search must start at a twice finer resolution
    fine, used_fine = rightmost_roots(
        model.collocation_matrix, model.characteristic_function, 2 * 0.04 / 0.1, 6, n_start=2 * used
    )
    assert used_fine >= 2 * used
    assert np.allclose(fine, roots, rtol=1e-10)
    # and they are the rightmost eigenvalues of a much finer collocation
    ev = sort_rightmost_last_axis(np.linalg.eigvals(model.collocation_matrix(256)))[:6]
    assert np.allclose(ev, roots, rtol=1e-8)


def test_low_speed_needs_and_gets_more_resolution():
    model = create_model(
        "delayed_tyre",
        "beregi_table1",
        {"caster_length": np.array([0.1, 0.1]), "towing_speed": np.array([0.5, 0.02])},
    )
    roots, used = model.characteristic_roots_with_resolution(4)
    assert used[1] > used[0] > 0
    assert np.all(np.abs(model.characteristic_function(roots)) < 1e-9 * np.abs(model._ja[:, None] * roots**2))


def test_ensemble_roots_equal_single_roots():
    speeds = np.array([0.08, 0.35, 1.2])
    ens = create_model("delayed_tyre", "beregi_table1", {"caster_length": 0.05, "towing_speed": speeds})
    r_ens = ens.characteristic_roots(4)
    for v, r in zip(speeds, r_ens, strict=True):
        single = create_model("delayed_tyre", "beregi_table1", {"caster_length": 0.05, "towing_speed": v})
        assert np.allclose(single.characteristic_roots(4), r, rtol=1e-10)
