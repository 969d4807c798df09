"""
The Cartesian target model of Sec. 4.2: independent x and y actuators.

Every tau seconds the target picks, per axis and i.i.d., an acceleration from the
finite set A = {k * a_unit : k in ``levels``} with probabilities ``probs``.  With
v_i = v_{i-1} + a_i tau and x_i = x_{i-1} + v_{i-1} tau + a_i tau^2 / 2, after
n = dt / tau steps

    x_n = x_0 + n tau v_0 + S_v + S_a,
    S_v = tau^2 sum_i a_i (n - i),      S_a = (tau^2 / 2) sum_i a_i.

``lattice_distribution`` enumerates the p^n sequences *exactly* by merging
equivalent ones: in units u = a_unit tau^2 / 2 the state (X, V) is an integer pair
with X_i = X_{i-1} + 2 V_{i-1} + k_i, V_i = V_{i-1} + k_i, so the search tree is a
lattice of O(n^3) nodes.  ``gaussian_moments`` gives the paper's means and
variances of S_v and S_a (for n >> 30 the sum is Gaussian); the variance of
S_v + S_a also needs twice their covariance tau^4 sigma^2 n (n - 1) / 4, which the
paper's separate Gaussians leave out.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import numpy as np


@dataclass(frozen=True)
class CartesianModel:
    """Acceleration set A = a_unit * levels with probabilities, decided every tau_s."""

    tau_s: float = 0.1
    a_unit_mps2: float = 1.0
    levels: tuple[int, ...] = (-1, 0, 1)
    probs: tuple[float, ...] = (1 / 3, 1 / 3, 1 / 3)

    def __post_init__(self) -> None:
        if len(self.levels) != len(self.probs) or abs(sum(self.probs) - 1.0) > 1e-9:
            raise ValueError('levels and probs must have equal lengths and probs sum to 1')

    @property
    def mu_mps2(self) -> float:
        """Return the mean acceleration."""
        return self.a_unit_mps2 * float(np.dot(self.levels, self.probs))

    @property
    def sigma2(self) -> float:
        """Return the acceleration variance."""
        k = np.asarray(self.levels, float) * self.a_unit_mps2
        return float(np.dot(self.probs, k * k) - self.mu_mps2 ** 2)


@functools.lru_cache(maxsize=64)
def lattice_distribution(model: CartesianModel, n: int) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (values_m, probs): the exact distribution of S_v + S_a on one axis.

    Values are sorted, probabilities sum to 1; equal sequences' end states are
    merged on the (X, V) lattice at every step (module docstring).
    """
    kmax = max(abs(k) for k in model.levels)
    nv = 2 * n * kmax + 1
    nx = 2 * n * n * kmax + 1
    grid = np.zeros((nx, nv))
    x0, v0 = n * n * kmax, n * kmax
    grid[x0, v0] = 1.0
    vs = np.arange(nv) - v0
    for _ in range(n):
        new = np.zeros_like(grid)
        for k, pk in zip(model.levels, model.probs):
            for j in np.flatnonzero(grid.any(axis=0)):
                shift = 2 * vs[j] + k
                col = grid[:, j]
                if shift >= 0:
                    new[shift:, j + k] += pk * col[:nx - shift]
                else:
                    new[:nx + shift, j + k] += pk * col[-shift:]
        grid = new
    px = grid.sum(axis=1)
    keep = px > 0
    unit = model.a_unit_mps2 * model.tau_s ** 2 / 2.0
    values = (np.arange(nx) - x0)[keep] * unit
    return values, px[keep] / px[keep].sum()


def gaussian_moments(model: CartesianModel, n: int) -> dict[str, float]:
    """
    Return the paper's moments (dt = n tau) and the exact variance of the sum.

    Keys: ``mean_Sv``, ``var_Sv``, ``mean_Sa``, ``var_Sa``, ``mean``, ``var``
    (var = var_Sv + var_Sa + 2 cov, cov = tau^4 sigma^2 n (n - 1) / 4).
    """
    tau, dt = model.tau_s, n * model.tau_s
    mu, s2 = model.mu_mps2, model.sigma2
    m_sv = 0.5 * dt * (dt - tau) * mu
    v_sv = dt * tau * (dt - tau) * (2 * dt - tau) * s2 / 6.0
    m_sa = 0.5 * dt * tau * mu
    v_sa = 0.25 * dt * tau ** 3 * s2
    cov = tau ** 4 * s2 * n * (n - 1) / 4.0
    return {'mean_Sv': m_sv, 'var_Sv': v_sv, 'mean_Sa': m_sa, 'var_Sa': v_sa,
            'mean': m_sv + m_sa, 'var': v_sv + v_sa + 2 * cov}


def predict_points(model: CartesianModel, n: int, v0, exact_max_n: int = 10,
                   n_sigma: float = 3.5, n_grid: int = 15,
                   max_bins: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """
    Return (offsets (M, 2), probs (M,)) of x_n - x_0 for initial velocity ``v0``.

    Exact lattice for n <= exact_max_n (values merged to at most ``max_bins`` bins per axis),
    otherwise a Gaussian (exact mean and variance) on an n_grid^2 grid over
    +-n_sigma sigma with normalised pdf weights.
    """
    v0 = np.asarray(v0, dtype=float)
    if n <= exact_max_n:
        vals, p = lattice_distribution(model, n)
        if len(vals) > max_bins:
            edges = np.linspace(vals[0], vals[-1], max_bins + 1)
            idx = np.clip(np.searchsorted(edges, vals, side='right') - 1, 0, max_bins - 1)
            pb = np.bincount(idx, p, max_bins)
            vb = np.bincount(idx, p * vals, max_bins) / np.where(pb > 0, pb, 1)
            vals, p = vb[pb > 0], pb[pb > 0]
    else:
        m = gaussian_moments(model, n)
        sd = math.sqrt(max(m['var'], 1e-18))
        vals = m['mean'] + sd * np.linspace(-n_sigma, n_sigma, n_grid)
        p = np.exp(-0.5 * ((vals - m['mean']) / sd) ** 2)
        p /= p.sum()
    gx, gy = np.meshgrid(vals, vals, indexing='ij')
    off = np.stack([gx.ravel(), gy.ravel()], axis=1) + n * model.tau_s * v0
    return off, np.outer(p, p).ravel()
