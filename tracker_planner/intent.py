"""
Intent inference: where is a goal-directed target going, and where will it be (Sec. 5).

The paper closes with "the intentions of the target could be speculated by the
observer in order to narrow the number of possible target routes".  Here the map's
destinations are known to the observer (``Scenario.destinations``), the target's
route and current destination are not.  :class:`IntentModel` keeps a Bayesian
posterior over hypotheses H = (destination 0, ..., destination n-1, undirected)
from the observed track:

- Likelihood (noisily rational, a Boltzmann policy over headings).  For a step
  of length s from x to x', the progress along the shortest free path to
  destination j is c_j = (D_j(x) - D_j(x')) / s, in [-1, 1] (D_j the geodesic
  distance field, ``strategies.geodesic.destination_fields``): a step straight
  along the shortest path has c_j = 1.  Then
  p(step | j) = (1 - eps) exp(beta c_j) / (2 pi I0(beta)) + eps / (2 pi) (a
  Boltzmann heading, or with probability eps = ``outlier_p`` any heading: a
  swerve around an obstacle, a turn) and p(step | undirected) = 1 / (2 pi).  Steps are taken once the target moved
  ``min_step_m`` since the last one (a resting target says nothing).
- Transitions (the target's behaviour): between steps of dt seconds a directed
  target changes its mind with probability 1 - (1 - change_of_mind_per_s)^dt,
  to one of the other destinations uniformly; the directed and undirected
  hypotheses swap mass at ``switch_per_s``; a target that reached destination j
  (within ``arrive_m``) will head for another one, so j's mass moves to the
  others.
- ``tempering`` scales the log-likelihood: successive steps of a real target are
  correlated (its heading noise lasts about a second), so they carry less evidence
  than independent ones would; the value is fitted on synthetic tracks for
  calibration (``bench/intent_calibration.py``), never on a test suite.

:meth:`IntentModel.predict` gives the distribution of the target's positions over the
next N stages: for each credible destination the route along its shortest free path
at the observed speed (held at the destination on arrival), with the weight of each
route at each stage from the posterior pushed through the change-of-mind transition
(a target that changes its mind is then assumed on the new destination's route from
where it is now), and the undirected hypothesis as the target staying put.

Pure core: numpy and the geodesic fields; no clocks (times are inputs).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from tracker_planner.scenario import Scenario
from tracker_planner.strategies.geodesic import destination_fields


@dataclass(frozen=True)
class IntentConfig:
    """
    Parameters of the intent model (see the module docstring).

    ``beta`` rationality of the Boltzmann heading policy; ``tempering`` the weight
    of each step's log-likelihood; ``outlier_p`` the chance of a step off the policy; ``change_of_mind_per_s`` the target's assumed
    chance per second of a new destination; ``undirected_prior`` and
    ``switch_per_s`` the undirected hypothesis' prior and swap rate;
    ``min_step_m`` the shortest step that counts; ``arrive_m`` the radius of an
    arrival; ``speed_window_s`` the track span the speed is estimated over.
    """

    beta: float = 12.0
    tempering: float = 0.7
    outlier_p: float = 0.4
    change_of_mind_per_s: float = 0.02
    undirected_prior: float = 0.2
    switch_per_s: float = 0.01
    min_step_m: float = 0.12
    arrive_m: float = 0.4
    speed_window_s: float = 3.0


@dataclass(frozen=True)
class Prediction:
    """
    Predicted target positions over the next N stages.

    ``routes`` (H, N+1, 2): position at stage k = 0..N under each hypothesis (the
    undirected one last: the target holds its position); ``weights`` (N+1, H): the
    probability of each route at each stage (rows sum to 1); ``stage_s`` the stage
    length and ``speed_mps`` the speed the routes move at.
    """

    routes: np.ndarray
    weights: np.ndarray
    stage_s: float
    speed_mps: float

    def most_likely(self) -> int:
        """Return the index of the route with the most weight over the horizon."""
        return int(np.argmax(self.weights.sum(axis=0)))

    def samples(self, k: int, min_weight: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Return (positions (M, 2), weights (M,)) of stage k, routes above min_weight."""
        w = self.weights[k]
        keep = w > min_weight
        return self.routes[keep, k], w[keep]


class IntentModel:
    """Posterior over a target's destination from its track (module docstring)."""

    def __init__(self, scenario: Scenario, destinations: Optional[Sequence] = None,
                 config: IntentConfig = IntentConfig()) -> None:
        dest = scenario.destinations if destinations is None else destinations
        self.destinations = np.asarray(dest, dtype=float).reshape(-1, 2)
        self.config = config
        self.n = len(self.destinations)
        if self.n:
            self.gg, self.fields = destination_fields(scenario, self.destinations, filled=True)
        else:
            self.gg, self.fields = None, []
        self._next: list = [None] * self.n
        b = float(config.beta)
        self._log_norm = math.log(float(np.i0(b)))  # log I0(beta): the Boltzmann normaliser
        self.reset()

    # ------------------------------------------------------------------ posterior

    def reset(self) -> None:
        """Forget the track: the prior (destinations uniform, undirected its prior)."""
        cfg = self.config
        if self.n == 0:
            self.posterior = np.array([1.0])
        else:
            self.posterior = np.append(np.full(self.n, (1.0 - cfg.undirected_prior) / self.n),
                                       cfg.undirected_prior)
        self.anchor: Optional[np.ndarray] = None
        self.last_t: Optional[float] = None
        self.track: list[tuple[float, float, float]] = []
        self.steps = 0

    def _transition(self, dt: float) -> None:
        cfg, p = self.config, self.posterior
        if self.n == 0 or dt <= 0:
            return
        h = 1.0 - (1.0 - cfg.change_of_mind_per_s) ** dt if self.n > 1 else 0.0
        d = p[:self.n]
        total = d.sum()
        moved = (1.0 - h) * d + h * (total - d) / max(self.n - 1, 1)
        s = 1.0 - (1.0 - cfg.switch_per_s) ** dt
        und = p[self.n]
        new_und = (1.0 - s) * und + s * total
        to_dir = s * und / self.n
        p[:self.n] = (1.0 - s) * moved + to_dir
        p[self.n] = new_und
        p /= p.sum()

    def _arrivals(self, x: np.ndarray) -> None:
        if self.n < 2:
            return
        near = np.hypot(*(self.destinations - x).T) < self.config.arrive_m
        p = self.posterior
        for j in np.flatnonzero(near):
            share = p[j] / (self.n - 1)
            p[:self.n] += share
            p[j] = 0.0
        p /= p.sum()

    def progress(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Return (n,): progress c_j in [-1, 1] of the step a -> b toward each destination."""
        pts = np.stack([a, b])
        s = float(np.hypot(*(b - a)))
        vals = np.array([self.gg.lookup(f, pts) for f in self.fields])   # (n, 2)
        c = (vals[:, 0] - vals[:, 1]) / max(s, 1e-9)
        return np.clip(np.where(np.isfinite(c), c, -1.0), -1.0, 1.0)

    def update(self, position, time_s: float) -> np.ndarray:
        """Add an observed target position at time_s; return the posterior (H,)."""
        x = np.asarray(position, dtype=float)
        if self.last_t is not None:
            self._transition(max(0.0, time_s - self.last_t))
        self.last_t = time_s
        self.track.append((time_s, float(x[0]), float(x[1])))
        if self.n == 0:
            return self.posterior
        if self.anchor is None:
            self.anchor = x
            self._arrivals(x)
            return self.posterior
        if float(np.hypot(*(x - self.anchor))) >= self.config.min_step_m:
            c = self.progress(self.anchor, x)
            beta, tau = float(self.config.beta), float(self.config.tempering)
            eps = float(self.config.outlier_p)
            lik = (1.0 - eps) * np.exp(beta * c - self._log_norm) + eps
            loglik = np.append(np.log(lik), 0.0) * tau
            logp = np.log(np.maximum(self.posterior, 1e-300)) + loglik
            logp -= logp.max()
            p = np.exp(logp)
            self.posterior = np.maximum(p / p.sum(), 1e-12)
            self.posterior /= self.posterior.sum()
            self.anchor = x
            self.steps += 1
        self._arrivals(x)
        return self.posterior

    @property
    def destination_posterior(self) -> np.ndarray:
        """Return (n,): the posterior of each destination (the undirected mass left out)."""
        return self.posterior[:self.n]

    def credible(self, threshold: float) -> Optional[int]:
        """Return the most probable destination if its posterior is >= threshold, else None."""
        if self.n == 0:
            return None
        j = int(np.argmax(self.destination_posterior))
        return j if self.posterior[j] >= threshold else None

    # ------------------------------------------------------------------ prediction

    def speed_estimate(self, bound_mps: float) -> float:
        """Return the target's recent moving speed (m/s), at most bound_mps (none: bound)."""
        if len(self.track) < 2:
            return float(bound_mps)
        tr = np.array(self.track)
        tr = tr[tr[:, 0] >= tr[-1, 0] - self.config.speed_window_s]
        if len(tr) < 2 or tr[-1, 0] - tr[0, 0] <= 0:
            return float(bound_mps)
        steps = np.hypot(*np.diff(tr[:, 1:], axis=0).T)
        dts = np.diff(tr[:, 0])
        ok = dts > 0
        v = steps[ok] / dts[ok]
        moving = v[v > 0.2 * bound_mps]
        if len(moving) == 0:
            return float(bound_mps)
        return float(min(bound_mps, np.median(moving)))

    def route(self, j: int, start, length_m: float) -> np.ndarray:
        """
        Return (M, 2): the shortest free path from start toward destination j, length_m long.

        It follows the grid's shortest-path tree of destination j (each node's
        neighbour on a shortest path, :func:`descent_pointers`) from the node of
        ``start``; it ends at the destination when that is nearer than length_m.
        """
        if self._next[j] is None:
            self._next[j] = descent_pointers(self.fields[j], self.gg.grid.resolution)
        nxt = self._next[j]
        xy = self.gg._xy
        node = int(self.gg.flat_index(np.asarray(start, dtype=float)[None])[0])
        pts = [np.asarray(start, dtype=float)]
        travelled = 0.0
        goal = self.destinations[j]
        while travelled < length_m:
            step = int(nxt[node])
            if step == node:
                break
            travelled += float(np.hypot(*(xy[step] - xy[node])))
            node = step
            pts.append(xy[node])
        if float(np.hypot(*(pts[-1] - goal))) < self.gg.grid.resolution * 1.5:
            pts.append(goal)
        return np.array(pts)

    def predict(self, position, n_stages: int, stage_s: float, speed_mps: float,
                min_weight: float = 0.1) -> Prediction:
        """
        Return the Prediction of the next ``n_stages`` stages from ``position``.

        Routes are traced only for destinations whose posterior is at least
        ``min_weight`` (the others hold position, with their weight).
        """
        x = np.asarray(position, dtype=float)
        n, h_count = self.n, self.n + 1
        routes = np.repeat(x[None, None, :], h_count, axis=0).repeat(n_stages + 1, axis=1)
        step = speed_mps * stage_s
        for j in range(n):
            if self.posterior[j] < min_weight:
                continue
            path = self.route(j, x, n_stages * step)
            routes[j] = resample(path, step * np.arange(n_stages + 1))
        weights = np.empty((n_stages + 1, h_count))
        saved = self.posterior.copy()
        weights[0] = saved
        for k in range(1, n_stages + 1):
            self._transition(stage_s)
            weights[k] = self.posterior
        self.posterior = saved
        return Prediction(routes, weights, float(stage_s), float(speed_mps))


def descent_pointers(field: np.ndarray, resolution: float) -> np.ndarray:
    """
    Return (ny*nx,) flat indices: each node's 8-neighbour on a shortest path down ``field``.

    The neighbour v minimising field[v] + |u - v| (the Dijkstra predecessor relation
    of a geodesic field); a node with no lower neighbour points to itself (the
    destination, or an unreachable node).
    """
    f = np.asarray(field, dtype=float)
    ny, nx = f.shape
    best = np.full(f.shape, np.inf)
    arg = np.arange(ny * nx).reshape(ny, nx)
    out = arg.copy()
    pad = np.full((ny + 2, nx + 2), np.inf)
    pad[1:-1, 1:-1] = f
    idx = np.full((ny + 2, nx + 2), -1)
    idx[1:-1, 1:-1] = arg
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if not (dx or dy):
                continue
            fv = pad[1 + dy:ny + 1 + dy, 1 + dx:nx + 1 + dx]
            cand = fv + resolution * math.hypot(dx, dy)
            better = (cand < best) & (fv < f - 1e-9)
            best = np.where(better, cand, best)
            out = np.where(better, idx[1 + dy:ny + 1 + dy, 1 + dx:nx + 1 + dx], out)
    return out.ravel()


def resample(path: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Return the points at arc lengths s along a polyline (held at its end)."""
    path = np.asarray(path, dtype=float)
    if len(path) == 1:
        return np.repeat(path, len(s), axis=0)
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.clip(s, 0.0, cum[-1])
    return np.stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])], axis=1)


def time_to_confidence(times_s: np.ndarray, p_true: np.ndarray, leg_start_s: float,
                       leg_end_s: float, level: float = 0.9) -> float:
    """Return the seconds from leg_start_s until p_true first reaches level (inf: never)."""
    t = np.asarray(times_s, dtype=float)
    p = np.asarray(p_true, dtype=float)
    hit = np.flatnonzero((t >= leg_start_s) & (t < leg_end_s) & (p >= level))
    return float(t[hit[0]] - leg_start_s) if len(hit) else math.inf


def reliability_table(p: np.ndarray, truth: np.ndarray, bins: int = 10) -> list[tuple]:
    """
    Return [(lo, hi, count, mean predicted, observed frequency)] per probability bin.

    ``p`` are predicted probabilities and ``truth`` whether each came true
    (calibrated: mean predicted ~ observed frequency in every bin).
    """
    p = np.asarray(p, dtype=float)
    y = np.asarray(truth, dtype=float)
    edges = np.linspace(0.0, 1.0, bins + 1)
    idx = np.clip(np.digitize(p, edges) - 1, 0, bins - 1)
    out = []
    for b in range(bins):
        m = idx == b
        cnt = int(m.sum())
        out.append((float(edges[b]), float(edges[b + 1]), cnt,
                    float(p[m].mean()) if cnt else math.nan,
                    float(y[m].mean()) if cnt else math.nan))
    return out


def expected_calibration_error(table: list[tuple]) -> float:
    """Return the count-weighted mean |predicted - observed| over a reliability table."""
    total = sum(row[2] for row in table)
    return sum(row[2] * abs(row[3] - row[4]) for row in table if row[2]) / max(total, 1)
