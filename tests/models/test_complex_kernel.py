"""The O(N) forms of the complex model's kernel (docs/kernels.md, "Cost of the complex model's rhs")
against the dense closed forms of (2.6), (2.18) on random states; tolerances are round-off."""

import numpy as np
import pytest

from uwsnake.currents import ShearCurrent
from uwsnake.models.chain import chain_matrices
from uwsnake.models.complex import (CANCELLATION_MAX, ComplexModel, chain_inertia_apply, chain_solve2,
                                    complex_derivatives, complex_dynamics_terms, complex_terms, complex_terms_size)
from uwsnake.models.hydrodynamics import FluidModel, drag_forces
from uwsnake.params import RobotParameters

RNG = np.random.default_rng(7)
EPS = np.finfo(float).eps

def derivatives_with_term(t, x, u, par, dx):
    """The plant's compiled derivative with its input as a fused loop gives it: the torques
    followed by the shared term :func:`complex_terms` at the same state."""
    term = np.empty(complex_terms_size(par))
    complex_terms(t, x, par, term)
    complex_derivatives(t, x, np.zeros(0), np.concatenate([u, term]), par, dx)

def random_state(n):
    return np.concatenate([RNG.uniform(-1.5, 1.5, n), RNG.uniform(-1, 1, 2), RNG.uniform(-2, 2, n),
                           RNG.uniform(-0.3, 0.3, 2)])


def dense_terms(model, x, fx, fy):
    """M_θ and F of (2.18) with the dense V, K (the link forces f given)."""
    p, mats, n = model.params, model.mats, model.n
    th, dth = x[:n], x[n + 2:2 * n + 2]
    d = th[:, None] - th[None, :]
    ml2 = p.link_mass * p.l ** 2
    M = p.link_inertia * np.eye(n) + ml2 * mats.V * np.cos(d)
    W = ml2 * mats.V * np.sin(d)
    s, c = np.sin(th), np.cos(th)
    tau = -p.c_theta_1 * dth - p.c_theta_2 * dth * np.abs(dth)
    F = -W @ dth ** 2 + tau + p.l * s * (mats.K @ fx) - p.l * c * (mats.K @ fy)
    return M, F


@pytest.mark.parametrize("n", [2, 3, 10, 18])
def test_chain_solve_equals_the_dense_inverse_of_d_dt(n):
    m = n - 1
    a, b = RNG.normal(size=m), RNG.normal(size=m)
    want_a, want_b = np.linalg.solve(chain_matrices(n).DDT, a), np.linalg.solve(chain_matrices(n).DDT, b)
    chain_solve2(a, b, m)
    scale = np.abs(want_a).max() + np.abs(want_b).max()
    np.testing.assert_allclose(a, want_a, rtol=0, atol=50 * n * EPS * scale)
    np.testing.assert_allclose(b, want_b, rtol=0, atol=50 * n * EPS * scale)


@pytest.mark.parametrize("n", [2, 3, 10, 18])
def test_link_forces_and_f_equal_the_dense_closed_form(n):
    """Constant current: f is the drag (2.13) on the dense link velocities (2.6) relative to v_c;
    M and F are (2.18) with the dense V and K."""
    model = ComplexModel(RobotParameters(n_links=n), current=(0.05, -0.02))
    par = np.asarray(model.kernel().params, float)
    for _ in range(4):
        x = random_state(n)
        M, F, fx, fy, G = np.empty(n * n), np.empty(n), np.empty(n), np.empty(n), np.empty(2 * n)
        rx, ry = complex_dynamics_terms(0.0, x, par, M, F, fx, fy, G)
        th, dth, pd = x[:n], x[n + 2:2 * n + 2], x[2 * n + 2:]
        xd, yd = model.link_velocities(np.sin(th), np.cos(th), dth, pd)
        p = model.params
        want_fx, want_fy = drag_forces(np.sin(th), np.cos(th), xd - 0.05, yd + 0.02, p.c_t, p.c_n)
        f_scale = np.abs(want_fx).max() + np.abs(want_fy).max()
        np.testing.assert_allclose(fx, want_fx, rtol=0, atol=100 * n * EPS * f_scale)
        np.testing.assert_allclose(fy, want_fy, rtol=0, atol=100 * n * EPS * f_scale)
        want_M, want_F = dense_terms(model, x, fx, fy)
        np.testing.assert_allclose(M.reshape(n, n), want_M, rtol=0, atol=20 * EPS * np.abs(want_M).max())
        np.testing.assert_allclose(F, want_F, rtol=0, atol=100 * n * EPS * np.abs(want_F).max())
        assert not G.any()
        np.testing.assert_allclose((rx, ry), (fx.sum() / p.total_mass, fy.sum() / p.total_mass), rtol=1e-13)


@pytest.mark.parametrize("n, current, inertia", [
    (2, (0.05, -0.02), None), (10, (0.05, -0.02), None), (18, (0.05, -0.02), None),
    (10, ShearCurrent((0.05, -0.02), gradient=((0.0, 0.02), (0.01, 0.0))), None),
    (10, (0.05, -0.02), 1e-7),                       # N²/κ > CANCELLATION_MAX: the dense Cholesky path
])
def test_derivative_solves_the_dense_equations_of_motion(n, current, inertia):
    """θ̈ from the O(N) Woodbury/block-tridiagonal solve equals ``M⁻¹(F − Dᵀu)`` with the dense M;
    p̈ = Σ f / (N m)."""
    rp = RobotParameters(n_links=n) if inertia is None else RobotParameters(n_links=n, link_inertia=inertia)
    model = ComplexModel(rp, current=current)
    kappa = rp.link_inertia / (rp.link_mass * rp.l ** 2)
    assert (n * n > CANCELLATION_MAX * kappa) == (inertia is not None)
    par = np.asarray(model.kernel().params, float)
    D = chain_matrices(n).D
    for _ in range(4):
        x, u = random_state(n), RNG.uniform(-1, 1, n - 1)
        M, F, fx, fy, G = np.empty(n * n), np.empty(n), np.empty(n), np.empty(n), np.empty(2 * n)
        rx, ry = complex_dynamics_terms(0.4, x, par, M, F, fx, fy, G)
        M = M.reshape(n, n)
        rhs = F - D.T @ u
        want = np.linalg.solve(M, rhs)
        dx = np.empty(2 * n + 4)
        derivatives_with_term(0.4, x, u, par, dx)
        # backward error of a stable solve: |M θ̈ − rhs| ≲ c ε (|M| |θ̈| + |rhs|), here with κ's cancellation
        bound = 200 * n * EPS * (np.abs(M) @ np.abs(want) + np.abs(rhs)).max() * max(1.0, 1.0 / kappa)
        assert np.abs(M @ dx[n + 2:2 * n + 2] - rhs).max() <= bound
        np.testing.assert_allclose(dx[n + 2:2 * n + 2], want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        np.testing.assert_allclose(dx[2 * n + 2:], (rx, ry), rtol=1e-14, atol=0)
        np.testing.assert_array_equal(dx[:n + 2], x[n + 2:])


def test_added_mass_keeps_the_dense_path_consistent():
    """With added mass M is the Schur complement: the derivative still solves M θ̈ = F − Dᵀu and
    p̈ = r − G θ̈."""
    n = 6
    model = ComplexModel(RobotParameters(n_links=n), current=(0.05, -0.02), fluid=FluidModel(added_mass=True))
    par = np.asarray(model.kernel().params, float)
    D = chain_matrices(n).D
    x, u = random_state(n), RNG.uniform(-1, 1, n - 1)
    M, F, fx, fy, G = np.empty(n * n), np.empty(n), np.empty(n), np.empty(n), np.empty(2 * n)
    rx, ry = complex_dynamics_terms(0.0, x, par, M, F, fx, fy, G)
    th_dd = np.linalg.solve(M.reshape(n, n), F - D.T @ u)
    dx = np.empty(2 * n + 4)
    derivatives_with_term(0.0, x, u, par, dx)
    np.testing.assert_allclose(dx[n + 2:2 * n + 2], th_dd, rtol=1e-10, atol=1e-10 * np.abs(th_dd).max())
    np.testing.assert_allclose(dx[2 * n + 2:], (rx - G[:n] @ th_dd, ry - G[n:] @ th_dd), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 10, 18])
def test_inertia_apply_equals_the_dense_mass_matrix(n):
    """chain_inertia_apply gives M_θ v with M_θ = J I + m l² V∘cos(θ_i − θ_j) of (2.18), and the
    O(N) shared term carries the same F and r as the dense terms."""
    model = ComplexModel(RobotParameters(n_links=n), current=(0.05, -0.02))
    par = np.asarray(model.kernel().params, float)
    kappa = par[5] / par[4]
    for _ in range(3):
        x, v = random_state(n), RNG.uniform(-1, 1, n)
        M, F, fx, fy, G = np.empty(n * n), np.empty(n), np.empty(n), np.empty(n), np.empty(2 * n)
        rx, ry = complex_dynamics_terms(0.2, x, par, M, F, fx, fy, G)
        out, a, b = np.empty(n), np.empty(max(n - 1, 1)), np.empty(max(n - 1, 1))
        s, c = np.sin(x[:n]), np.cos(x[:n])
        chain_inertia_apply(s, c, kappa, par[5], v, out, a, b, n)
        want = M.reshape(n, n) @ v
        np.testing.assert_allclose(out, want, rtol=0, atol=50 * n * EPS * (np.abs(M.reshape(n, n)) @ np.abs(v)).max())
        term = np.empty(complex_terms_size(par))
        assert term.size == 3 * n + 2
        complex_terms(0.2, x, par, term)
        np.testing.assert_allclose(term[:n], F, rtol=0, atol=50 * n * EPS * np.abs(F).max())
        np.testing.assert_allclose(term[n:2 * n], s, rtol=0, atol=2 * EPS)
        np.testing.assert_allclose(term[3 * n:], (rx, ry), rtol=1e-14, atol=0)
