"""FRF of Eq. 3, remnant, FRF SD and variance decomposition (bdft.frf)."""

from __future__ import annotations

import numpy as np
import pytest
from bdft import frf, models, signals

FS = 100.0
N = 8192
T = np.arange(N) / FS
BINS = signals.disturbance_bins()
OMEGA = signals.disturbance_table()["omega"].to_numpy()
TRUE = (27.0, 6.5, 0.7, 0.1)


def synthetic_run(remnant_sd=0.0, seed=0):
    """Acceleration, target and an input = target + exact Eq. 4 response + white remnant."""
    table = signals.disturbance_table()
    accel = signals.disturbance_acceleration(T, table)
    target = signals.target_signal(T, "y")
    # steady-state response of H to a(t) = -sum A w^2 sin(w t + phi): complex-amplitude scaling
    H = models.frequency_response("gain_msd_delay", TRUE, OMEGA)
    amp = table["accel_amplitude"].to_numpy()
    phase = table["phase"].to_numpy()
    bdft = -np.sin(np.multiply.outer(T, OMEGA) + phase + np.angle(H)) @ (amp * np.abs(H))
    rng = np.random.default_rng(seed)
    u = target + bdft + remnant_sd * rng.standard_normal(N)
    return u, accel, target, H


def test_exact_frf_at_all_ten_lines():
    u, accel, target, H = synthetic_run()
    lines, _ = frf.analyse_window(u, accel, target, BINS, signals.excited_bins(), 3)
    H_hat = lines["H_re"].to_numpy() + 1j * lines["H_im"].to_numpy()
    assert len(lines) == 10
    # only floating-point error: the lines are exact DFT bins, no leakage from the target
    np.testing.assert_allclose(H_hat, H, rtol=1e-9, atol=0)


def test_line_amplitude_is_sine_amplitude_and_parseval():
    x = 3.0 * np.sin(2 * np.pi * 5 * T / 81.92 + 0.3) + 0.5
    X = frf.window_dft(x)
    assert abs(frf.line_amplitude(X, N, [5])[0]) == pytest.approx(3.0, rel=1e-12)
    rng = np.random.default_rng(1)
    y = rng.standard_normal(N)
    P = frf.line_power(frf.window_dft(y), N)
    assert P.sum() == pytest.approx(np.var(y), rel=1e-12)


def test_remnant_bins_skip_forcing_lines_and_dc():
    excluded = signals.excited_bins()
    nb = frf.remnant_bins(5, 3, excluded, N // 2 - 1)
    # below 5: 4, (3 = target y, 2 = target z skipped), 1, (0 = DC); above: 6, (7 target), 8, 9
    assert nb.tolist() == [1, 4, 6, 8, 9]
    assert not set(nb) & set(excluded)


def test_frf_sd_matches_monte_carlo_spread():
    """sigma_H = sqrt(2 P) / |A| is the SD of H_hat under white remnant; 200 realisations give
    the empirical SD within 15 % (sampling error of an SD from 200 draws ~5 %, plus the error
    of the 6-bin remnant estimate averaged over runs)."""
    sd_remnant = 2.0
    H_hats, sds = [], []
    for seed in range(200):
        u, accel, target, H = synthetic_run(sd_remnant, seed)
        lines, _ = frf.analyse_window(u, accel, target, BINS, signals.excited_bins(), 3)
        H_hats.append(lines["H_re"].to_numpy() + 1j * lines["H_im"].to_numpy())
        sds.append(lines["H_sd"].to_numpy())
    H_hats = np.array(H_hats)
    empirical = np.sqrt(np.mean(np.abs(H_hats - H) ** 2, axis=0))
    predicted = np.sqrt(np.mean(np.array(sds) ** 2, axis=0))
    np.testing.assert_allclose(predicted, empirical, rtol=0.15)


def test_variance_decomposition():
    u, accel, target, H = synthetic_run(1.0)
    _, summary = frf.analyse_window(u, accel, target, BINS, signals.excited_bins(), 3)
    assert summary["var_u"] == pytest.approx(np.var(u))
    # the disturbance-frequency variance is the BDFT sines' variance: sum (A |H|)^2 / 2,
    # plus the white remnant's share at 10 bins (10 * 2 sigma^2 / N)
    amp = signals.disturbance_table()["accel_amplitude"].to_numpy() * np.abs(H)
    assert summary["var_u_fd"] == pytest.approx(np.sum(amp**2) / 2 + 20.0 / N, rel=0.02)
    assert summary["bdft_ratio_pct"] == pytest.approx(100 * summary["var_u_fd"] / summary["var_u"])
    assert summary["var_e"] == pytest.approx(np.var(target - u))
    # the error at the disturbance lines is minus the BDFT there
    assert summary["var_e_fd"] == pytest.approx(summary["var_u_fd"], rel=1e-9)


def test_intermodulation_products_of_the_thesis_targets():
    """Issue 13's list: for y (targets 3, 7, 19) 19-7-7 = 5, 2*7-3 = 11, 19+7-3 = 23; for z
    (2, 13, 17) 13-2 = 11 and 3*17 = 51 land on disturbance lines."""
    y = frf.intermodulation_products([3, 7, 19])
    assert "19-7-7" in y[5] and "7+7-3" in y[11] and "19+7-3" in y[23]
    assert y[6] == ["3+3"] and "3+3+3" in y[9]
    z = frf.intermodulation_products([2, 13, 17])
    assert "13-2" in z[11] and "17+17+17" in z[51]
    assert max(y) == 57 and 0 not in y  # 3 * 19; DC left out
    table = frf.harmonic_coincidences(signals.disturbance_bins(),
                                      {"y": [3, 7, 19], "z": [2, 13, 17]})
    hit = table[table["coincides"]]
    assert hit[["axis", "k"]].values.tolist() == [["y", 1], ["y", 2], ["y", 3], ["z", 2],
                                                 ["z", 5]]
    assert hit["lowest_order"].tolist() == [3, 3, 3, 2, 3]


def test_remnant_skips_target_harmonics():
    forcing = np.union1d(signals.disturbance_bins(), signals.target_bins(None))
    before = frf.remnant_bins(5, 3, forcing, 4000)
    assert {6, 9} <= set(before.tolist())  # 2 x 3 and 3 x 3, harmonics of target line 3
    excluded = frf.remnant_excluded_bins(forcing, signals.target_bins("y"))
    after = frf.remnant_bins(5, 3, excluded, 4000)
    assert not {6, 9} & set(after.tolist())
    np.testing.assert_array_equal(frf.target_harmonics([3, 7]), [6, 9, 14, 21])
