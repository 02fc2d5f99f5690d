"""Non-parametric BDFT estimate: DFT of the measurement window and the FRF of Eq. 3 (Part I).

The measurement window of a pursuit run holds exactly one period T_m = 81.92 s of every
multisine (8192 samples at 100 Hz), so each sine of Table 1 sits on one DFT bin and no window
function is needed (Section III.B.1). Conventions of this module:

- DFT: ``X = numpy.fft.rfft(x)`` of the window, mean included (bin 0 is never used).
- Line value: ``X_line = 2 X[n] / N``, the complex amplitude of the sine on bin ``n`` (unit of
  ``x``: mm for the input, m/s^2 for the acceleration). A sine ``a sin(w t + phi)`` on bin ``n``
  has ``|X_line| = a``.
- Line power: ``P[n] = 2 |X[n]|^2 / N^2`` (unit of x squared), the variance a line adds to x;
  by Parseval ``var(x) = sum_{0<n<N/2} P[n] + |X[N/2]|^2 / N^2``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def window_dft(x: np.ndarray) -> np.ndarray:
    """One-sided DFT ``numpy.fft.rfft`` of one measurement window (no window function)."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 4:
        raise ValueError(f"a measurement window must be a 1-D signal, got shape {x.shape}")
    return np.fft.rfft(x)


def line_amplitude(X: np.ndarray, n_samples: int, bins) -> np.ndarray:
    """Complex line amplitudes ``2 X[bins] / N`` (unit of the signal) of a DFT ``X``."""
    return 2.0 * np.asarray(X)[np.asarray(bins, dtype=int)] / n_samples


def line_power(X: np.ndarray, n_samples: int) -> np.ndarray:
    """Power per bin ``2 |X[n]|^2 / N^2`` (variance contribution, unit of the signal squared).

    Bin 0 (the mean) is set to 0; the Nyquist bin, which has no mirror, gets ``|X|^2 / N^2``.
    """
    P = 2.0 * np.abs(np.asarray(X)) ** 2 / n_samples**2
    P[0] = 0.0
    if n_samples % 2 == 0:
        P[-1] /= 2.0
    return P


def frequency_response_function(U: np.ndarray, A: np.ndarray, bins) -> np.ndarray:
    """FRF of Eq. 3 at the disturbance lines: H(j w_d) = S_fd,u / S_fd,fd = U[n_d] / A[n_d].

    ``U``: DFT of the screen input u [mm]; ``A``: DFT of the cabin acceleration f_d [m/s^2];
    ``bins``: the disturbance bins n_d. With one window (one periodogram) the cross-spectral
    density is conj(A) U / N and the auto-spectral density |A|^2 / N, so their ratio is U / A.
    Unit: mm/(m/s^2).
    """
    bins = np.asarray(bins, dtype=int)
    U_d = np.asarray(U)[bins]
    A_d = np.asarray(A)[bins]
    if np.any(np.abs(A_d) == 0.0):
        raise ValueError(f"the acceleration has no power at disturbance bins {bins[A_d == 0]}")
    return U_d / A_d


def remnant_bins(line_bin: int, n_each_side: int, excluded, n_max: int) -> np.ndarray:
    """The ``n_each_side`` nearest bins below and above ``line_bin`` that carry no forcing.

    Bins in ``excluded`` (disturbance and target lines of both axes) and bin 0 (the mean) are
    skipped; the search stops at bin 1 and at ``n_max`` (the last bin below Nyquist), so lines
    near the low edge may get fewer bins below them.
    """
    excluded = set(int(b) for b in excluded) | {0}
    below: list[int] = []
    b = line_bin - 1
    while len(below) < n_each_side and b >= 1:
        if b not in excluded:
            below.append(b)
        b -= 1
    above: list[int] = []
    b = line_bin + 1
    while len(above) < n_each_side and b <= n_max:
        if b not in excluded:
            above.append(b)
        b += 1
    return np.array(sorted(below + above), dtype=int)


def remnant_power(P: np.ndarray, bins, n_each_side: int, excluded) -> tuple[np.ndarray, np.ndarray]:
    """Remnant power at each line: the mean line power ``P`` of its neighbouring free bins.

    Returns (remnant power per line [unit^2 per bin], number of bins used per line). The
    remnant is the part of u correlated with neither forcing function; it is broadband, so its
    power at a disturbance bin is estimated by the power of the nearest bins without forcing.
    """
    n_max = P.size - 2
    out = np.empty(len(bins))
    used = np.empty(len(bins), dtype=int)
    for i, b in enumerate(np.asarray(bins, dtype=int)):
        nb = remnant_bins(int(b), n_each_side, excluded, n_max)
        if nb.size == 0:
            raise ValueError(f"no free bins around line {b} for the remnant estimate")
        out[i] = P[nb].mean()
        used[i] = nb.size
    return out, used


def frf_standard_deviation(remnant_var: np.ndarray, A_line: np.ndarray) -> np.ndarray:
    """SD of each FRF point [mm/(m/s^2)] from the remnant: sigma_H = sqrt(P_n) / |A_line|.

    Model of a line: U = H A + N with remnant N, a zero-mean circular complex variable with
    E|N|^2 equal to the remnant power at that bin. Then H_hat = U / A = H + N / A, so
    E|H_hat - H|^2 = E|N|^2 / |A|^2. With line amplitudes (``2 X / N_samples``) the remnant
    power per bin P_n = 2 |X|^2 / N_samples^2 corresponds to E|N_line|^2 = 2 P_n; the returned
    sigma_H = sqrt(2 P_n) / |A_line| is the SD of the complex FRF point (each of its real and
    imaginary parts has SD sigma_H / sqrt(2)). The logged acceleration is taken as noise-free.
    """
    return np.sqrt(2.0 * np.asarray(remnant_var)) / np.abs(np.asarray(A_line))


def fd_variance(P: np.ndarray, bins) -> float:
    """Variance of a signal at the disturbance lines (Parseval): sum of its line powers there."""
    return float(np.sum(P[np.asarray(bins, dtype=int)]))


def analyse_window(
    u: np.ndarray,
    accel: np.ndarray,
    target: np.ndarray,
    disturbance_bins,
    excluded_bins,
    n_each_side: int,
) -> tuple[pd.DataFrame, dict]:
    """FRF, remnant and variance decomposition of one run's measurement window.

    ``u`` screen input [mm], ``accel`` cabin acceleration [m/s^2], ``target`` [mm], all of one
    window (same length N). ``excluded_bins``: bins of every forcing line (disturbance and the
    targets of both axes), skipped by the remnant estimate.

    Returns (per-line table: k, n, U_re, U_im, A_re, A_im, H_re, H_im, H_sd, remnant_var,
    n_remnant_bins; summary: var_u, var_u_fd, bdft_ratio_pct, var_e, var_e_fd), with the error
    e = target - u. Variances are of the window with its mean removed (ddof 0) [mm^2].
    """
    u = np.asarray(u, dtype=float)
    accel = np.asarray(accel, dtype=float)
    target = np.asarray(target, dtype=float)
    N = u.size
    if accel.size != N or target.size != N:
        raise ValueError("u, acceleration and target windows differ in length")
    bins = np.asarray(disturbance_bins, dtype=int)
    if bins.max() >= N // 2:
        raise ValueError(f"disturbance bins {bins} do not fit a window of {N} samples")
    U = window_dft(u)
    A = window_dft(accel)
    E = window_dft(target - u)
    Pu = line_power(U, N)
    Pe = line_power(E, N)
    H = frequency_response_function(U, A, bins)
    rem, used = remnant_power(Pu, bins, n_each_side, excluded_bins)
    U_line = line_amplitude(U, N, bins)
    A_line = line_amplitude(A, N, bins)
    lines = pd.DataFrame(
        {
            "k": np.arange(1, bins.size + 1),
            "n": bins,
            "U_re": U_line.real,
            "U_im": U_line.imag,
            "A_re": A_line.real,
            "A_im": A_line.imag,
            "H_re": H.real,
            "H_im": H.imag,
            "H_sd": frf_standard_deviation(rem, A_line),
            "remnant_var": rem,
            "n_remnant_bins": used,
        }
    )
    var_u = float(np.var(u))
    var_u_fd = fd_variance(Pu, bins)
    summary = {
        "var_u": var_u,
        "var_u_fd": var_u_fd,
        "bdft_ratio_pct": 100.0 * var_u_fd / var_u if var_u > 0 else float("nan"),
        "var_e": float(np.var(target - u)),
        "var_e_fd": fd_variance(Pe, bins),
    }
    return lines, summary


# --------------------------------------------------------------------------- frequency grid


def intermodulation_products(target_bins, max_order: int = 3) -> dict[int, list[str]]:
    """Bins reached by 2nd- and 3rd-order harmonics and intermodulation products of target lines.

    A static nonlinearity of order m acting on a sum of sines at bins n_i puts power at every
    |sum of m signed bins| (e.g. 2 n_a, n_a + n_b, |n_a - n_b|; 3 n_a, 2 n_a +- n_b,
    n_a +- n_b +- n_c). Returns bin -> the products landing there (text such as "19-7-7"),
    orders 2..``max_order``, bin 0 (DC) left out. A target line itself reached by a product
    (e.g. 7 + 7 - 7) is listed too.
    """
    from itertools import combinations_with_replacement, product

    bins = sorted(int(b) for b in target_bins)
    out: dict[int, set[str]] = {}
    for order in range(2, max_order + 1):
        for combo in combinations_with_replacement(bins, order):
            for signs in product((1, -1), repeat=order - 1):
                terms = [(1, combo[0])] + list(zip(signs, combo[1:], strict=True))
                value = sum(s * b for s, b in terms)
                if value == 0:
                    continue
                if value < 0:
                    terms = [(-s, b) for s, b in terms]
                    value = -value
                terms = sorted(terms, key=lambda t: (-t[0], -t[1]))
                text = str(terms[0][1]) + "".join(f"{'+' if s > 0 else '-'}{b}"
                                                  for s, b in terms[1:])
                out.setdefault(value, set()).add(text)
    return {b: sorted(v) for b, v in sorted(out.items())}


def harmonic_coincidences(disturbance_bins, target_bins: dict[str, np.ndarray],
                          max_order: int = 3, omega_m: float | None = None) -> pd.DataFrame:
    """Disturbance lines that coincide with 2nd/3rd-order products of one axis' target lines.

    ``target_bins``: axis -> target bins (e.g. {"y": [3, 7, 19], "z": [2, 13, 17]}). Any
    nonlinearity of the target-following (the thesis measured a speed-dependent drag latency)
    puts coherent power at these lines, which biases H_hat there and which the neighbouring-bin
    remnant cannot see. Returns one row per axis and disturbance line: axis, k (1-based line
    number), n (bin), omega [rad/s] (with ``omega_m``), coincides (bool), products (text, ";"
    separated), lowest_order.
    """
    rows = []
    for axis, tb in target_bins.items():
        products = intermodulation_products(tb, max_order)
        for k, n in enumerate(np.asarray(disturbance_bins, dtype=int), start=1):
            hits = products.get(int(n), [])
            orders = [1 + t.count("+") + t.count("-") for t in hits]
            rows.append({"axis": axis, "k": k, "n": int(n),
                         "omega": float(n * omega_m) if omega_m else np.nan,
                         "coincides": bool(hits), "products": "; ".join(hits),
                         "lowest_order": min(orders) if orders else np.nan})
    return pd.DataFrame(rows, columns=["axis", "k", "n", "omega", "coincides", "products",
                                       "lowest_order"])


def target_harmonics(target_bins, orders=(2, 3)) -> np.ndarray:
    """Bins of the 2nd and 3rd harmonics (2 n, 3 n) of target lines n."""
    bins = np.asarray(target_bins, dtype=int)
    return np.unique(np.concatenate([o * bins for o in orders])) if bins.size else bins


def remnant_excluded_bins(forcing_bins, target_bins, orders=(2, 3)) -> np.ndarray:
    """Bins the remnant estimate skips: every forcing line and the 2nd/3rd harmonics of the
    condition's target lines (:func:`target_harmonics`; e.g. bins 6 and 9 of target line 3
    next to disturbance line 1), which carry target-following power under any nonlinearity
    rather than remnant. The intermodulation products are only reported
    (:func:`harmonic_coincidences`): below bin 30 they cover nearly every free bin."""
    return np.union1d(np.asarray(forcing_bins, dtype=int), target_harmonics(target_bins, orders))


def frequency_grid_table(disturbance_bins, target_bins: dict[str, np.ndarray], omega_m: float,
                         n_each_side: int, forcing_bins, skip_harmonics: bool = True,
                         max_order: int = 3) -> pd.DataFrame:
    """identification/frequency_grid.tsv: per target axis and disturbance line, the 2nd/3rd-order
    target products that coincide with it (:func:`harmonic_coincidences`) and the remnant bins
    its SD comes from (``remnant_bins``; with ``skip_harmonics`` the target harmonics are
    skipped, ``harmonic_bins_skipped`` lists those that would have been used)."""
    table = harmonic_coincidences(disturbance_bins, target_bins, max_order, omega_m)
    used, skipped = [], []
    n_max = 10**6
    for row in table.itertuples():
        plain = remnant_bins(row.n, n_each_side, forcing_bins, n_max)
        excluded = (remnant_excluded_bins(forcing_bins, target_bins[row.axis]) if skip_harmonics
                    else np.asarray(forcing_bins))
        now = remnant_bins(row.n, n_each_side, excluded, n_max)
        used.append(" ".join(map(str, now)))
        skipped.append(" ".join(str(b) for b in plain if b not in set(now.tolist())
                                and b in set(target_harmonics(target_bins[row.axis]).tolist())))
    table["remnant_bins"] = used
    table["harmonic_bins_skipped"] = skipped
    return table
