"""Parametric BDFT models fitted to the FRF: Eq. 4/5.3 with the cost of Eq. 5 (Part I III.B.2).

The thesis minimised Eq. 5 with MATLAB's interior-point ``fmincon`` from the initial values of
Table 2. Here (:func:`fit_frf`):

1. Starts: the Table 2 initial values, a grid over natural frequency x delay (the delay-phase
   trade-off: a delay can be traded for an extra 2 pi of phase at the highest lines, a classic
   local minimum) with the gain set from the lowest line, and ``n_starts`` uniform random
   points inside the bounds (``numpy.random.default_rng(seed)``: deterministic).
2. From every start (all at once, vectorised) a bounded Levenberg-Marquardt fit (projected
   steps, analytic Jacobian) of the relative complex errors e_k = (H_hat_k - H_k) / H_hat_k,
   i.e. of the smooth sum of |e_k|^2.
3. The ``n_refine`` best distinct solutions are refined on the exact Eq. 5 cost
   J = sum_k |e_k| by majorise-minimise (iteratively reweighted least squares):
   |e| <= (|e|^2 / |e0| + |e0|) / 2, so each weighted least-squares solve of
   sum |e_k|^2 / |e0_k| cannot increase J. The best one is polished by the same iteration with
   scipy's bounded trust-region-reflective solver (``least_squares(method="trf")``). (Taking residuals
   sqrt(|e_k|) instead makes the sum of squares exactly J, but Gauss-Newton on a square-root
   residual overshoots by a factor of two at every step and converges badly.)

Parameters within ``bound_tolerance`` x (upper - lower) of a bound are flagged. Standard
errors are linearised (:func:`linearised_covariance`), VAF as in
:func:`bdft.models.variance_accounted_for` (re-exported here).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from bdft.models import STRUCTURES, batch_response, frequency_response, model_jacobian
from bdft.models import variance_accounted_for as variance_accounted_for  # re-exported

_TOL = 1e-10
"""Relative decrease of J below which the Eq. 5 refinement stops."""
_MM_EPS = 1e-10
"""Floor of |e_k| in the majorise-minimise weights (relative error, dimensionless)."""
_SCREEN_RTOL = 1e-10
"""Relative decrease of the smooth cost below which a start's screening stops (converged)."""
COSTS = ("eq5", "ml")
"""Costs of config ``fit.cost``: ``eq5`` the thesis' sum of |relative errors| (Eq. 5), ``ml``
the variance-weighted sum sum_k |H_hat_k - H_k|^2 / sigma_H,k^2 (maximum likelihood)."""


@dataclass(frozen=True)
class FitSettings:
    """Bounds and optimiser settings of one model structure (config ``model`` and ``fit``)."""

    structure: str
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    initial: tuple[float, ...]
    n_starts: int = 12
    seed: int = 0
    bound_tolerance: float = 1e-3
    mm_iterations: int = 50
    n_refine: int = 3
    cost: str = "eq5"
    degenerate_median_error: float = 0.5
    se_mismatch: bool = True

    @property
    def names(self) -> tuple[str, ...]:
        return STRUCTURES[self.structure]

    @classmethod
    def from_config(cls, config: dict) -> FitSettings:
        """Settings from a (schema-validated) workflow config."""
        structure = config["model"]["structure"]
        spec = config["model"]["structures"][structure]
        if tuple(spec["parameters"]) != STRUCTURES[structure]:
            raise ValueError(
                f"model.structures.{structure}.parameters must be {list(STRUCTURES[structure])}"
            )
        fit = config.get("fit", {})
        return cls(
            structure=structure,
            lower=tuple(map(float, spec["lower"])),
            upper=tuple(map(float, spec["upper"])),
            initial=tuple(map(float, spec["initial"])),
            n_starts=int(fit.get("n_starts", 12)),
            seed=int(fit.get("seed", 0)),
            bound_tolerance=float(fit.get("bound_tolerance", 1e-3)),
            cost=str(fit.get("cost", "eq5")),
            degenerate_median_error=float(fit.get("degenerate_median_error", 0.5)),
            se_mismatch=bool(fit.get("se_mismatch", True)),
        )

    def __post_init__(self):
        if self.cost not in COSTS:
            raise ValueError(f"fit.cost must be one of {list(COSTS)}, got {self.cost!r}")


@dataclass
class FitResult:
    structure: str
    params: np.ndarray
    se: np.ndarray
    at_bound: np.ndarray
    cost: float
    n_starts: int
    n_starts_converged: int
    names: tuple[str, ...] = field(default=())
    cost_function: str = "eq5"
    degenerate: bool = False

    def as_dict(self) -> dict:
        out: dict = {}
        for i, name in enumerate(self.names):
            out[name] = float(self.params[i])
        for i, name in enumerate(self.names):
            out[f"se_{name}"] = float(self.se[i])
        for i, name in enumerate(self.names):
            out[f"at_bound_{name}"] = bool(self.at_bound[i])
        out["cost"] = float(self.cost)
        out["cost_function"] = self.cost_function
        out["degenerate"] = bool(self.degenerate)
        out["n_starts"] = int(self.n_starts)
        out["n_starts_converged"] = int(self.n_starts_converged)
        return out


def relative_error(H_hat: np.ndarray, H_model: np.ndarray) -> np.ndarray:
    """Relative complex error of each line, e_k = (H_hat_k - H_k) / H_hat_k [-] (Eq. 5)."""
    H_hat = np.asarray(H_hat)
    return (H_hat - np.asarray(H_model)) / H_hat


def relative_error_cost(H_hat: np.ndarray, H_model: np.ndarray) -> float:
    """Cost of Eq. 5: J = sum_k |(H_hat(j w_k) - H(j w_k | theta)) / H_hat(j w_k)| [-].

    ``H_hat``: FRF of Eq. 3 at the disturbance lines; ``H_model``: model response there (both
    complex, mm/(m/s^2)). The sum runs over the N_d = 10 lines.
    """
    return float(np.sum(np.abs(relative_error(H_hat, H_model))))


def _stack(z: np.ndarray) -> np.ndarray:
    """Complex vector/matrix (K, ...) -> real (2K, ...): real parts then imaginary parts."""
    return np.concatenate([z.real, z.imag], axis=0)


def _starts(settings: FitSettings, omega: np.ndarray, H_hat: np.ndarray) -> np.ndarray:
    """Start points: Table 2 initial, an omega x tau grid, and seeded random points."""
    lo = np.array(settings.lower)
    hi = np.array(settings.upper)
    span = hi - lo
    gain0 = float(np.abs(H_hat[0]))  # static gain estimate from the lowest line
    starts = [np.array(settings.initial)]
    omegas = (3.0, 6.0, 10.0)
    taus = (0.02, 0.08, 0.15, 0.3)
    for w in omegas:
        for tau in taus:
            if settings.structure == "gain_msd_delay":
                starts.append(np.array([gain0, w, settings.initial[2], tau]))
            else:  # mass_spring_damper_delay: G/k static gain, sqrt(k/m), b/(2 sqrt(km))
                k = min(hi[3], 0.9 * hi[0] / max(gain0, 1e-9))
                m = k / w**2
                b = 2.0 * 0.7 * np.sqrt(k * m)
                starts.append(np.array([gain0 * k, m, b, k, tau]))
    rng = np.random.default_rng(settings.seed)
    starts += list(lo + span * rng.random((settings.n_starts, lo.size)))
    inner_lo = lo + 1e-6 * span
    inner_hi = hi - 1e-6 * span
    return np.clip(np.array(starts), inner_lo, inner_hi)


def _batch_model(structure: str, X: np.ndarray, omega: np.ndarray, jac: bool = True):
    """Responses (S, K) and Jacobians (S, K, P) of S parameter vectors X (S, P) at once.

    The same formulas as :func:`bdft.models.frequency_response` and
    :func:`bdft.models.model_jacobian`, broadcast over the rows of X.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return batch_response(structure, X, omega, jac)


def _damped_steps(A, g, diag, lam):
    """Solve A_s step_s = -g_s for every row; a singular A_s falls back to a scaled gradient."""
    try:
        return np.linalg.solve(A, -g[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        steps = -g / (diag * (1.0 + lam[:, None]))
        for i in range(len(A)):  # row by row, so one singular row does not change the others
            try:
                steps[i] = np.linalg.solve(A[i], -g[i])
            except np.linalg.LinAlgError:
                pass
        return steps


def _batch_lm(structure, omega, H_hat, X, lo, hi, W, iterations, lam=None, rtol=None):
    """Projected Levenberg-Marquardt on sum_k W_k |e_k|^2 for every row of X at once.

    A trust-region method for box bounds: steps that leave the box are projected onto it and
    accepted only when the weighted cost falls (else the damping grows). ``H_hat`` is one FRF
    (K,) shared by the rows or one per row (S, K), so that the starts of many runs are fitted
    in one batch. Every row takes at least one step; a row then stops on its own when its
    damping reaches 1e12 (no step lowers its cost) or its cost is zero, so its result does not
    depend on which other rows share the batch. With ``rtol``, a row also stops once an
    accepted step lowers its cost by less than rtol of it (converged: without this, a row would
    spend some 40 more rejected steps raising its damping to the limit). Used to screen many
    starts and for the inner solves of the Eq. 5 refinement; returns (X, cost, damping).
    """
    X = X.copy()
    S, P = X.shape
    H_hat = np.broadcast_to(H_hat, (S, omega.size))
    sw = np.broadcast_to(np.sqrt(W), (S, omega.size))
    lam = np.full(S, 1e-3) if lam is None else lam.copy()

    def evaluate(X, sw, H_hat):
        H, dH = _batch_model(structure, X, omega)
        e = sw * (H_hat - H) / H_hat
        return e, dH

    e, dH = evaluate(X, sw, H_hat)
    cost = np.sum(np.abs(e) ** 2, axis=1)
    cost = np.where(np.isfinite(cost), cost, np.inf)
    eye = np.eye(P)
    active = np.ones(S, dtype=bool)
    for _ in range(iterations):
        a = np.flatnonzero(active)
        if a.size == 0:
            break
        swa, Ha, la = sw[a], H_hat[a], lam[a]
        Jc = -(swa / Ha)[:, :, None] * dH[a]  # de/dtheta (S, K, P)
        Jr = np.concatenate([Jc.real, Jc.imag], axis=1)
        ea = e[a]
        r = np.concatenate([ea.real, ea.imag], axis=1)
        JtJ = np.einsum("skp,skq->spq", Jr, Jr)
        g = np.einsum("skp,sk->sp", Jr, r)
        diag = np.maximum(np.einsum("spp->sp", JtJ), 1e-12)
        A = JtJ + la[:, None, None] * diag[:, :, None] * eye
        with np.errstate(invalid="ignore", over="ignore"):
            step = _damped_steps(A, g, diag, la)
            step = np.where(np.isfinite(step), step, 0.0)
            X_new = np.clip(X[a] + step, lo, hi)
            e_new, dH_new = evaluate(X_new, swa, Ha)
            cost_new = np.sum(np.abs(e_new) ** 2, axis=1)
        better = np.isfinite(cost_new) & (cost_new < cost[a])
        converged = (better & (cost[a] - cost_new <= rtol * cost[a]) if rtol is not None
                     else np.zeros(a.size, dtype=bool))
        ab = a[better]
        X[ab] = X_new[better]
        e[ab] = e_new[better]
        dH[ab] = dH_new[better]
        cost[ab] = cost_new[better]
        lam[a] = np.where(better, np.maximum(la / 3.0, 1e-12), np.minimum(la * 4.0, 1e12))
        active[a] = (lam[a] < 1e12) & (cost[a] != 0.0) & ~converged
    return X, cost, lam


def _eq5_costs(structure, omega, H_hat, X):
    H, _ = _batch_model(structure, X, omega, jac=False)
    return np.sum(np.abs((H_hat - H) / H_hat), axis=1)


def _mm_step(structure, omega, H_hat, X, lo, hi, lam):
    """One majorise-minimise step of Eq. 5 for every row of X (weights from the current X)."""
    H, _ = _batch_model(structure, X, omega, jac=False)
    W = 1.0 / np.maximum(np.abs((H_hat - H) / H_hat), _MM_EPS)
    X, _, lam = _batch_lm(structure, omega, H_hat, X, lo, hi, W, 2, lam)
    return X, lam


def _refine_eq5(structure, omega, H_hat, X0, lo, hi, iterations, run_of_row=None):
    """Majorise-minimise refinement of the rows of X0 on the Eq. 5 cost; returns (X, J).

    Each step minimises sum_k |e_k|^2 / max(|e0_k|, eps), a majoriser of J at the current
    errors e0, by projected Levenberg-Marquardt steps. Near an optimum where a line's error
    goes to zero (typical of a sum of moduli) the plain iteration converges linearly and
    slowly, so it is accelerated by SQUAREM extrapolation (Varadhan & Roland 2008, scheme S3):
    an extrapolated point is kept only when its cost is lower, so J never increases.
    ``H_hat`` is (K,) or one FRF per row (S, K); ``run_of_row`` (S,) says which run a row
    refines (default: all rows the same run), for dropping rows that are far above their own
    run's best.
    """
    X = X0.copy()
    H_hat = np.broadcast_to(H_hat, (len(X), omega.size))
    run_of_row = np.zeros(len(X), dtype=int) if run_of_row is None else np.asarray(run_of_row)
    J = _eq5_costs(structure, omega, H_hat, X)
    lam = np.full(len(X), 1e-3)
    active = np.ones(len(X), dtype=bool)
    for it in range(iterations):
        a = np.flatnonzero(active)
        Xa, la, Ha = X[a], lam[a], H_hat[a]
        X1, la = _mm_step(structure, omega, Ha, Xa, lo, hi, la)
        X2, la = _mm_step(structure, omega, Ha, X1, lo, hi, la)
        r = X1 - Xa
        v = X2 - X1 - r
        nr = np.linalg.norm(r, axis=1)
        nv = np.linalg.norm(v, axis=1)
        alpha = np.minimum(np.where(nv > 0, -nr / np.maximum(nv, 1e-300), -1.0), -1.0)
        Xe = np.clip(Xa - 2.0 * alpha[:, None] * r + (alpha**2)[:, None] * v, lo, hi)
        Xe, la = _mm_step(structure, omega, Ha, Xe, lo, hi, la)
        Je = _eq5_costs(structure, omega, Ha, Xe)
        J2 = _eq5_costs(structure, omega, Ha, X2)
        use_e = np.isfinite(Je) & (Je < J2)
        X_new = np.where(use_e[:, None], Xe, X2)
        J_new = np.where(use_e, Je, J2)
        better = J_new < J[a]
        gain = np.where(better, J[a] - J_new, 0.0)
        X[a[better]] = X_new[better]
        J[a[better]] = J_new[better]
        lam[a] = la
        active[a[gain <= _TOL * np.maximum(J[a], 1e-300)]] = False
        # a candidate far above its run's best one after a few steps is another basin: drop it
        if it >= 3:
            best = np.full(run_of_row.max() + 1, np.inf)
            np.minimum.at(best, run_of_row, J)
            active &= J <= 1.05 * best[run_of_row]
        if not active.any():
            break
    return X, J


def refine_eq5(omega: np.ndarray, H_hat: np.ndarray, X0: np.ndarray, settings: FitSettings,
               iterations: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """Minimise Eq. 5 from given start points only: no screening, no multi-start.

    ``omega`` (K,) [rad/s]; ``H_hat`` (R, K) complex FRFs [mm/(m/s^2)]; ``X0`` (R, P) a start
    per row in ``settings.structure``'s parameters. The majorise-minimise refinement of
    :func:`fit_frfs` (SQUAREM-accelerated, J never increases) for every row at once, until J
    falls by less than 1e-10 of itself; returns (X (R, P), J (R,)). For cost surfaces whose
    minimum near the start is the one wanted (e.g. the validation's pseudo-true values).
    """
    lo, hi = np.array(settings.lower), np.array(settings.upper)
    H_hat = np.atleast_2d(np.asarray(H_hat, dtype=complex))
    X0 = np.clip(np.atleast_2d(np.asarray(X0, dtype=float)), lo, hi)
    return _refine_eq5(settings.structure, np.asarray(omega, dtype=float), H_hat, X0, lo, hi,
                       iterations, np.arange(len(X0)))


def _solve_runs(structure, omega, H_hat, X0, lo, hi, weights, max_nfev=None):
    """Bounded trust-region-reflective least squares (scipy ``trf``) of sqrt(w_k) e_k for the
    rows of X0 (one run each, H_hat and weights (R, K)) as one problem.

    The runs' residuals are stacked; the Jacobian is block-diagonal (a run's residuals depend on
    its own parameters only), so the solution is every run's own, found in one scipy call
    instead of R. Returns the parameters (R, P).
    """
    from scipy.optimize import least_squares  # imported when first needed (start-up time)

    n_runs, n_par = X0.shape
    sw = np.sqrt(weights)
    rows = np.arange(n_runs)

    def fun(x):
        H, _ = _batch_model(structure, x.reshape(n_runs, n_par), omega, jac=False)
        e = sw * (H_hat - H) / H_hat
        return np.concatenate([e.real, e.imag], axis=1).ravel()

    def jac(x):
        _, dH = _batch_model(structure, x.reshape(n_runs, n_par), omega)
        Jc = -(sw / H_hat)[:, :, None] * dH
        blocks = np.concatenate([Jc.real, Jc.imag], axis=1)  # (R, 2K, P)
        full = np.zeros((n_runs, blocks.shape[1], n_runs, n_par))
        full[rows, :, rows, :] = blocks
        return full.reshape(n_runs * blocks.shape[1], n_runs * n_par)

    lo_all, hi_all = np.tile(lo, n_runs), np.tile(hi, n_runs)
    span = hi_all - lo_all
    x0 = np.clip(X0.ravel(), lo_all + 1e-12 * span, hi_all - 1e-12 * span)
    res = least_squares(
        fun, x0, jac=jac, bounds=(lo_all, hi_all), method="trf", x_scale="jac",
        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=max_nfev,
    )
    return res.x.reshape(n_runs, n_par)


def _polish_eq5(structure, omega, H_hat, X, lo, hi, iterations=5):
    """Final majorise-minimise steps on Eq. 5 with scipy's bounded trf solver, for the rows of
    X (one run each, H_hat (R, K)) at once (:func:`_solve_runs`); a run keeps a step only when
    its own J falls, and stops when J no longer falls by more than 1e-12 of itself."""
    X = X.copy()
    J = _eq5_costs(structure, omega, H_hat, X)
    active = J > 0.0
    for _ in range(iterations):
        a = np.flatnonzero(active)
        if a.size == 0:
            break
        H, _ = _batch_model(structure, X[a], omega, jac=False)
        e = np.abs((H_hat[a] - H) / H_hat[a])
        X_new = _solve_runs(structure, omega, H_hat[a], X[a], lo, hi,
                            1.0 / np.maximum(e, _MM_EPS), 100)
        J_new = _eq5_costs(structure, omega, H_hat[a], X_new)
        better = J_new < J[a]
        done = ~better | (J[a] - J_new <= 1e-12 * J[a])
        X[a[better]] = X_new[better]
        J[a[better]] = J_new[better]
        active[a[done]] = False
    return X, J


def linearised_covariance(
    structure: str, params: np.ndarray, omega: np.ndarray, H_hat: np.ndarray, H_sd: np.ndarray
) -> np.ndarray:
    """Covariance of the unweighted least-squares fit of the relative errors (linearised).

    Not the estimator the pipeline reports (kept for comparison, see
    :func:`m_estimator_covariance`): with J_e = de/dtheta (stacked real and imaginary parts) and
    the FRF noise delta_k (circular complex, E|delta_k|^2 = H_sd_k^2), e_k moves by
    delta_k H_k / H_hat_k^2, so Sigma_e = diag(H_sd_k^2 |H_k|^2 / |H_hat_k|^4 / 2) per real
    component and Cov = (J_e' J_e)^-1 J_e' Sigma_e J_e (J_e' J_e)^-1 (sandwich). NaN where
    J_e' J_e is numerically singular.
    """
    H_model = frequency_response(structure, params, omega)
    Je = _stack(-model_jacobian(structure, params, omega) / H_hat[:, None])
    sig = np.asarray(H_sd) * np.abs(H_model) / np.abs(H_hat) ** 2 / np.sqrt(2.0)
    sig2 = np.concatenate([sig, sig]) ** 2
    JtJ = Je.T @ Je
    n = JtJ.shape[0]
    if np.linalg.cond(JtJ) > 1e12:
        return np.full((n, n), np.nan)
    inv = np.linalg.inv(JtJ)
    meat = Je.T @ (sig2[:, None] * Je)
    return inv @ meat @ inv


def relative_error_sd(H_hat: np.ndarray, H_model: np.ndarray, H_sd: np.ndarray) -> np.ndarray:
    """SD s_k of the complex relative error e_k of Eq. 5 caused by the FRF noise [-].

    e_k = (H_hat_k - H_k) / H_hat_k moves by delta_k H_k / H_hat_k^2 when H_hat_k moves by
    delta_k (circular, E|delta_k|^2 = H_sd_k^2), so s_k = H_sd_k |H_k| / |H_hat_k|^2 (each real
    component has SD s_k / sqrt(2)).
    """
    return np.asarray(H_sd) * np.abs(np.asarray(H_model)) / np.abs(np.asarray(H_hat)) ** 2


def _free_covariance(bread: np.ndarray, meat: np.ndarray, free: np.ndarray) -> np.ndarray:
    """A^-1 B A^-1 over all parameters, with NaN rows/columns for those at a bound.

    The free parameters' SEs are the marginal ones of the whole sandwich, not those with the
    bounded parameter held fixed. Held fixed (the conditional covariance of the free block
    alone) assumes the bound is the truth; where noise pinned the estimate there, the other
    parameters absorb the difference, and the conditional SEs are far too small: on three
    seeds of the default cohort, runs with omega or zeta at a bound gave |z| of 4.4-7.4 for
    the other parameters against their pseudo-true values, and 0.2-2.0 with the marginal SEs
    (docs/statistics.md, section 1). With G at a bound the two differ by about 10 %.
    """
    n = bread.shape[0]
    out = np.full((n, n), np.nan)
    free = np.asarray(free, dtype=bool)
    if not free.any() or not np.all(np.isfinite(bread)) or np.linalg.cond(bread) > 1e12:
        return out
    inv = np.linalg.inv(bread)
    full = inv @ meat @ inv
    idx = np.flatnonzero(free)
    out[np.ix_(idx, idx)] = full[np.ix_(idx, idx)]
    return out


def rice_moments(nu: np.ndarray, n_grid: int = 2001) -> dict[str, np.ndarray]:
    """Moments of the direction u = e/|e| of a 2-D residual e ~ N(m, sigma^2 I), |m| = nu sigma.

    In the frame of m (first axis along m), with e = rho (cos phi, sin phi) and the Rice
    density, for each noncentrality ``nu`` [-] (array): ``cos2`` = E cos^2 phi, ``sin2`` =
    E sin^2 phi, ``cos`` = E cos phi (E sin phi = 0), and ``cos2_rho``, ``sin2_rho`` =
    sigma E[cos^2 phi / rho], sigma E[sin^2 phi / rho] (dimensionless). The angle integrals
    are Bessel functions (int e^{a cos phi} cos^n phi dphi), the radial ones a trapezoid rule
    on t = rho/sigma in [0, nu + 12] with ``n_grid`` points (relative error about 1e-5). At
    nu = 0: cos2 = sin2 = 1/2, cos = 0, cos2_rho = sin2_rho = sqrt(pi/2)/2; for nu >> 1:
    cos2 -> 1, sin2 -> 1/nu^2, cos2_rho -> 1/nu, sin2_rho -> 1/nu^3.
    """
    nu = np.atleast_1d(np.asarray(nu, dtype=float))
    mismatched = nu != 0.0
    if mismatched.all():
        return _rice_moments(nu, n_grid)
    # the noise-dominated lines (nu = 0, most of them) share one row, computed once per n_grid;
    # each row of the trapezoid rule is its own, so the values are those of a row-wise call
    noise = _rice_moments_of_noise(n_grid)
    out = {k: np.full(nu.shape, v) for k, v in noise.items()}
    if mismatched.any():
        for k, v in _rice_moments(nu[mismatched], n_grid).items():
            out[k][mismatched] = v
    return out


@functools.lru_cache(maxsize=4)
def _rice_moments_of_noise(n_grid: int) -> dict[str, float]:
    return {k: float(v[0]) for k, v in _rice_moments(np.zeros(1), n_grid).items()}


def _rice_moments(nu: np.ndarray, n_grid: int) -> dict[str, np.ndarray]:
    from scipy.special import ive  # imported when first needed (start-up time)

    t = np.linspace(0.0, 1.0, n_grid)[None, :] * (nu[:, None] + 12.0)
    a = t * nu[:, None]
    gauss = np.exp(-0.5 * (t - nu[:, None]) ** 2)
    i0, i1, i2 = ive(0, a), ive(1, a), ive(2, a)
    moments = {
        "cos2": t * gauss * (i0 + i2) / 2, "sin2": t * gauss * (i0 - i2) / 2,
        "cos": t * gauss * i1,
        "cos2_rho": gauss * (i0 + i2) / 2, "sin2_rho": gauss * (i0 - i2) / 2,
    }
    return {k: np.trapezoid(v, t, axis=1) for k, v in moments.items()}


def mismatch_threshold(n_lines: int, alpha: float = 0.05,
                       H_dof: np.ndarray | None = None) -> np.ndarray | float:
    """The value of |e_k|^2 / s_k^2 [-] that noise alone exceeds at one of a run's ``n_lines``
    lines with probability ``alpha`` (Bonferroni: alpha / n_lines per line).

    With s_k known the ratio is Exp(1) (|e|^2 of a circular complex normal of variance s^2),
    threshold ln(n_lines / alpha); with s_k estimated from a remnant of ``H_dof`` = d degrees
    of freedom (2 per remnant bin) it is F(2, d), whose upper tail P(F > x) = (1 + 2x/d)^(-d/2)
    gives the quantile in closed form, x = d/2 ((alpha / n_lines)^(-2/d) - 1) (per line, the
    shape of ``H_dof``; scipy.stats.f.isf to 1e-12, tests/test_fit.py). E.g. 10 lines, alpha
    0.05: 5.30 known, 8.51 with 12 degrees of freedom (6 remnant bins), 11.0 with 8.
    """
    p = alpha / n_lines
    if H_dof is None:
        return float(-np.log(p))
    d = np.asarray(H_dof, dtype=float)
    return d / 2.0 * (p ** (-2.0 / d) - 1.0)


def m_estimator_covariance(
    structure: str, params: np.ndarray, omega: np.ndarray, H_hat: np.ndarray, H_sd: np.ndarray,
    free: np.ndarray | None = None, mismatch: bool = False, mismatch_alpha: float = 0.05,
    H_dof: np.ndarray | None = None,
) -> np.ndarray:
    """Sandwich covariance of the Eq. 5 estimate, an M-estimator with rho(e_k) = |e_k|.

    Per line, with J_k = de_k/dtheta (2 x P, real and imaginary part), the residual e_k at the
    solution is 2-D Gaussian around its systematic part m_k (the model mismatch) with SD
    s_k / sqrt(2) per component (:func:`relative_error_sd`, the FRF noise):

    - score psi_k = J_k' u_k with u_k = e_k / |e_k|; the meat is B = sum_k J_k' Var(u_k) J_k;
    - curvature of |e|: (I - u u') / |e|; the bread is A = sum_k J_k' E[(I - u u')/|e|] J_k.

    ``mismatch=False`` takes every line as noise-dominated (m_k = 0): E[u u'] = I/2 and
    E[1/|e|] = sqrt(pi)/s_k (Rayleigh), so B = sum_k J_k' J_k / 2 and A = sum_k sqrt(pi)/(2 s_k)
    J_k' J_k. ``mismatch=True`` (the default of config ``fit.se_mismatch``) takes, at the lines
    whose residual its noise does not explain, the expectations of the Rice distribution of
    e_k (:func:`rice_moments`): where the mismatch dominates a line, its curvature is ~1/|m_k|
    across m_k and ~0 along it, so it informs the fit like a least-squares line of SD s_k, not
    like a precise L1 line. The noncentrality |m_k| / (s_k / sqrt 2) is estimated from the
    fitted residual by E|e_k|^2 = |m_k|^2 + s_k^2, the direction of m_k taken as that of e_k,
    at the lines where the noise does not explain the residual: |e_k|^2 / s_k^2 above the
    1 - mismatch_alpha / K quantile of its distribution under noise alone, F(2, H_dof_k) with
    s_k from a remnant of H_dof_k degrees of freedom (2 per remnant bin, Eq. 3), Exp(1) where
    ``H_dof`` is None (s_k known). So no line of a run passes by chance with probability about
    1 - mismatch_alpha (family-wise over its K lines); the other lines are taken as
    noise-dominated. Estimated at every line from one noisy residual each, the noncentrality is
    overstated where the mismatch is moderate, and the SEs were too wide (coverage G 0.972,
    zeta 0.977 on six seeds of the default cohort); without the Rice moments omega's were too
    narrow (coverage 0.918). With the test: G 0.955, omega 0.933, zeta 0.962, tau 0.952 (about
    860 runs, docs/statistics.md). With a strong arm mode (relative mismatch 8-28 % at lines 7-10 against
    3 % noise) the noise-only formula's SEs are about 30 % small (tests/test_validation.py).
    Huber (1967), White (1982).

    Cov = c A^-1 B A^-1 with the degrees-of-freedom factor c = 2K / (2K - P) (the HC1
    correction of MacKinnon & White 1985: 2K real residuals, P parameters),
    without which the asymptotic formula is about 10 % low for K = 10 lines in a seeded Monte
    Carlo (tests/test_fit.py). The unweighted least-squares formula
    (:func:`linearised_covariance`) lets the noisy low lines dominate. ``free`` (P,) bool:
    parameters not at a bound; the others get NaN, and the free ones their marginal SEs of the
    whole sandwich (:func:`_free_covariance`).
    Units: those of the parameters squared.
    """
    H_model = frequency_response(structure, params, omega)
    Jc = -model_jacobian(structure, params, omega) / np.asarray(H_hat)[:, None]  # (K, P)
    s = np.maximum(relative_error_sd(H_hat, H_model, H_sd), 1e-12)
    e = relative_error(H_hat, H_model)
    if mismatch:
        # noncentrality of each line's residual (moment estimate, E|e|^2 = |m|^2 + s^2), at
        # the lines whose residual the noise does not explain (family-wise over the K lines)
        ratio = np.abs(e) ** 2 / s**2
        mismatched = ratio > mismatch_threshold(e.size, mismatch_alpha, H_dof)
        nu = np.where(mismatched, np.sqrt(2.0 * np.clip(ratio - 1.0, 0.0, None)), 0.0)
    else:
        nu = np.zeros_like(s)
    mom = rice_moments(nu)
    sigma = s / np.sqrt(2.0)                            # SD of each real component of e
    # per line, in the frame of e: J_k rotated so that its first row is along e
    c, sn = np.cos(np.angle(e)), np.sin(np.angle(e))
    J_along = c[:, None] * Jc.real + sn[:, None] * Jc.imag      # (K, P)
    J_across = -sn[:, None] * Jc.real + c[:, None] * Jc.imag

    def weighted(w_along, w_across):
        return (np.einsum("k,kp,kq->pq", w_along, J_along, J_along)
                + np.einsum("k,kp,kq->pq", w_across, J_across, J_across))

    # score psi_k = J_k' u_k: variance (centred, E u = (E cos, 0) in the frame of m)
    meat = weighted(mom["cos2"] - mom["cos"] ** 2, mom["sin2"])
    # curvature of |e|: (I - u u') / |e|, i.e. sin^2/rho along m and cos^2/rho across it
    bread = weighted(mom["sin2_rho"] / sigma, mom["cos2_rho"] / sigma)
    free = np.ones(Jc.shape[1], dtype=bool) if free is None else np.asarray(free, dtype=bool)
    n_res, n_par = 2 * Jc.shape[0], Jc.shape[1]
    factor = n_res / (n_res - n_par) if n_res > n_par else np.nan
    return factor * _free_covariance(bread, meat, free)


def weighted_ls_covariance(
    structure: str, params: np.ndarray, omega: np.ndarray, H_hat: np.ndarray, H_sd: np.ndarray,
    free: np.ndarray | None = None,
) -> np.ndarray:
    """Covariance of the maximum-likelihood (variance-weighted least-squares) estimate.

    Cost J = sum_k |H_hat_k - H_k|^2 / sigma_k^2 (:func:`ml_cost`): residual r_k = (H_hat_k -
    H_k) / sigma_k, whose real and imaginary parts have variance 1/2 each, so with J_r = dr/dtheta
    (stacked) Cov = (J_r' J_r)^-1 / 2, the usual WLS sandwich with the weights equal to the
    inverse noise variances. ``free`` as in :func:`m_estimator_covariance`.
    """
    Jc = -model_jacobian(structure, params, omega) / np.asarray(H_sd)[:, None]
    Jr = _stack(Jc)
    info = Jr.T @ Jr
    free = np.ones(Jc.shape[1], dtype=bool) if free is None else np.asarray(free, dtype=bool)
    return _free_covariance(info, info / 2.0, free)


def ml_cost(H_hat: np.ndarray, H_model: np.ndarray, H_sd: np.ndarray) -> float:
    """Variance-weighted (maximum-likelihood) cost J = sum_k |H_hat_k - H_k|^2 / sigma_H,k^2 [-].

    The negative log-likelihood (up to constants) of circular Gaussian FRF noise with the SDs
    sigma_H of the remnant (bdft.frf.frf_standard_deviation); config ``fit.cost: ml``.
    """
    return float(np.sum(np.abs(np.asarray(H_hat) - np.asarray(H_model)) ** 2
                        / np.asarray(H_sd) ** 2))


def degenerate_fit(H_hat: np.ndarray, H_model: np.ndarray, median_error: float = 0.5) -> bool:
    """The degenerate solution of Eq. 5: one line fitted almost exactly, the others not at all.

    With G -> 0 and zeta -> 0 the model is ~0 except at a resonance placed on one line, which it
    fits (|e| ~ 0), while every other line has e_k = 1 - H_k / H_hat_k ~ 1: J ~ N_d - 1, lower
    than J at the truth when the low lines are noisy. Detected whatever the cost from the
    relative errors |e_k| (Eq. 5) of the fit: degenerate when the median of |e_k| over the lines
    other than the best-fitted one is at least ``median_error`` (config
    ``fit.degenerate_median_error``, default 0.5). The degenerate minimum gives 1; on the
    default cohort the sound fits stay below 0.3, sub-11 run 16 VER gives 1.0 and (before
    subject 5's renumbering, issue 16) sub-05 runs 15 and 14 HOR gave 0.87 and 0.64.
    """
    e = np.abs(relative_error(H_hat, H_model))
    if e.size < 2:
        return False
    others = np.delete(e, int(np.argmin(e)))
    return bool(np.median(others) >= median_error)


def fit_frf(
    omega: np.ndarray, H_hat: np.ndarray, H_sd: np.ndarray | None, settings: FitSettings,
    H_dof: np.ndarray | None = None,
) -> FitResult:
    """Fit ``settings.structure`` to an FRF by minimising Eq. 5 (see the module docstring).

    ``omega`` [rad/s], ``H_hat`` complex FRF [mm/(m/s^2)] and ``H_sd`` its SD per line (or
    None: no standard errors), ``H_dof`` the degrees of freedom of each SD (2 per remnant bin:
    frf.analyse_window's n_remnant_bins; None: taken as known). Deterministic for given
    settings. One run of :func:`fit_frfs`.
    """
    H_hat = np.asarray(H_hat, dtype=complex)[None, :]
    sd = None if H_sd is None else np.asarray(H_sd, dtype=float)[None, :]
    dof = None if H_dof is None else np.asarray(H_dof, dtype=float)[None, :]
    return fit_frfs(omega, H_hat, sd, settings, dof)[0]


def fit_frfs(
    omega: np.ndarray, H_hat: np.ndarray, H_sd: np.ndarray | None, settings: FitSettings,
    H_dof: np.ndarray | None = None, groups=None,
) -> list[FitResult]:
    """Fit ``settings.structure`` to R FRFs at the same lines at once (Eq. 5 per run).

    ``omega`` (K,) [rad/s]; ``H_hat`` (R, K) complex FRFs [mm/(m/s^2)]; ``H_sd`` (R, K) their
    SDs or None; ``H_dof`` (R, K) the SDs' degrees of freedom (:func:`fit_frf`). Every run's starts are screened and refined in one vectorised batch (the
    Python overhead of an iteration is paid once for all runs); each row of the batch stops on
    its own, so screening and refinement do not depend on the other runs. The polish is one
    scipy problem per group of runs (:func:`_polish_eq5`; ``groups`` (R,) labels the runs'
    groups, default one group of all), whose shared trust region couples the runs of a group
    slightly: one run at a time gives the same costs within about 1e-10 (relative). Its dense
    Jacobian makes a group's polish grow with the cube of its runs (a participant's 8 runs:
    0.1 s; 72 runs: 20 s), so a batch of many participants is polished participant by
    participant (``groups``), which gives each run the result of its participant's own call.
    """
    omega = np.asarray(omega, dtype=float)
    H_hat = np.atleast_2d(np.asarray(H_hat, dtype=complex))
    n_runs = H_hat.shape[0]
    if n_runs == 0:
        return []
    structure = settings.structure
    lo = np.array(settings.lower)
    hi = np.array(settings.upper)
    span = hi - lo
    starts = [_starts(settings, omega, H_hat[r]) for r in range(n_runs)]
    n_starts = len(starts[0])
    X0 = np.concatenate(starts)
    run_of_start = np.repeat(np.arange(n_runs), n_starts)
    H_rows = H_hat[run_of_start]
    # 2. screen every start of every run on the smooth relative-error cost
    X, _, _ = _batch_lm(structure, omega, H_rows, X0, lo, hi, np.ones(H_rows.shape), 80,
                        rtol=_SCREEN_RTOL)
    if settings.cost == "ml":
        if H_sd is None:
            raise ValueError("fit.cost ml needs the FRF SDs H_sd")
        sd = np.atleast_2d(np.asarray(H_sd, dtype=float))
        W = np.abs(H_hat) ** 2 / np.maximum(sd, 1e-300) ** 2  # |H_hat - H|^2/sd^2 = W |e|^2
        X, _, _ = _batch_lm(structure, omega, H_rows, X, lo, hi, W[run_of_start], 200,
                            rtol=_SCREEN_RTOL)
        costs = _ml_costs(structure, omega, H_rows, sd[run_of_start], X)
    else:
        costs = _eq5_costs(structure, omega, H_rows, X)
    costs = np.where(np.isfinite(costs), costs, np.inf).reshape(n_runs, n_starts)
    X = X.reshape(n_runs, n_starts, -1)
    n_conv = [int(np.sum(costs[r] <= costs[r].min() * 1.01 + 1e-12)) for r in range(n_runs)]
    group_rows = _group_rows(groups, n_runs)
    if settings.cost == "ml":
        # the weighted LM minimised the ML cost itself: polish the best start of each run
        best_x = X[np.arange(n_runs), np.argmin(costs, axis=1)]
        X_final = np.empty_like(best_x)
        for g in group_rows:
            X_final[g] = _solve_runs(structure, omega, H_hat[g], best_x[g], lo, hi, W[g], 200)
        J_final = _ml_costs(structure, omega, H_hat, sd, X_final)
        J_best = _ml_costs(structure, omega, H_hat, sd, best_x)
        keep = ~(J_final <= J_best)  # scipy's solution unless it is worse
        X_final[keep], J_final[keep] = best_x[keep], J_best[keep]
    else:
        X_final, J_final = _fit_eq5(structure, omega, H_hat, X, costs, lo, hi, settings,
                                    group_rows)
    results = []
    tol = settings.bound_tolerance * span
    for r in range(n_runs):
        x, J = X_final[r], float(J_final[r])
        at_bound = (x - lo <= tol) | (hi - x <= tol)
        if H_sd is None:
            se = np.full(x.size, np.nan)
        else:
            sd_r = np.asarray(H_sd, dtype=float)[r]
            if settings.cost == "eq5":
                dof_r = None if H_dof is None else np.asarray(H_dof, dtype=float)[r]
                cov = m_estimator_covariance(structure, x, omega, H_hat[r], sd_r, free=~at_bound,
                                             mismatch=settings.se_mismatch, H_dof=dof_r)
            else:
                cov = weighted_ls_covariance(structure, x, omega, H_hat[r], sd_r, free=~at_bound)
            se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        H_model = frequency_response(structure, x, omega)
        results.append(FitResult(
            structure=structure, params=x, se=se, at_bound=at_bound, cost=J,
            n_starts=n_starts, n_starts_converged=n_conv[r], names=settings.names,
            cost_function=settings.cost,
            degenerate=degenerate_fit(H_hat[r], H_model, settings.degenerate_median_error),
        ))
    return results


def _group_rows(groups, n_runs: int) -> list[np.ndarray]:
    """The run indices of each group (in the order of first appearance); one group of all runs
    when ``groups`` is None."""
    if groups is None:
        return [np.arange(n_runs)]
    groups = np.asarray(groups)
    if groups.shape != (n_runs,):
        raise ValueError(f"groups must label each of the {n_runs} runs, not {groups.shape}")
    _, first = np.unique(groups, return_index=True)
    return [np.flatnonzero(groups == groups[i]) for i in np.sort(first)]


def _ml_costs(structure, omega, H_hat, H_sd, X):
    H, _ = _batch_model(structure, X, omega, jac=False)
    return np.sum(np.abs(H_hat - H) ** 2 / H_sd**2, axis=1)


def _fit_eq5(structure, omega, H_hat, X, costs, lo, hi, settings, group_rows=None):
    """Step 3 of the module docstring: refine each run's best distinct screened solutions on
    Eq. 5 itself and polish the best one, one scipy problem per group of runs
    (``group_rows``: :func:`_group_rows`, default all runs together); returns (X (R, P),
    J (R,))."""
    n_runs = H_hat.shape[0]
    span = hi - lo
    chosen, run_of_row = [], []
    for r in range(n_runs):
        picked: list[np.ndarray] = []
        for i in np.argsort(costs[r], kind="stable"):
            if all(np.max(np.abs(X[r, i] - c) / span) > 1e-3 for c in picked):
                picked.append(X[r, i])
            if len(picked) == settings.n_refine:
                break
        chosen += picked
        run_of_row += [r] * len(picked)
    run_of_row = np.array(run_of_row)
    Xr, Jr = _refine_eq5(structure, omega, H_hat[run_of_row], np.array(chosen), lo, hi,
                         settings.mm_iterations, run_of_row)
    best = [np.flatnonzero(run_of_row == r)[np.argmin(Jr[run_of_row == r])] for r in range(n_runs)]
    X_best = Xr[best]
    X_out, J_out = np.empty_like(X_best), np.empty(n_runs)
    for g in group_rows if group_rows is not None else _group_rows(None, n_runs):
        X_out[g], J_out[g] = _polish_eq5(structure, omega, H_hat[g], X_best[g], lo, hi)
    return X_out, J_out
