"""Cohort simulator of the experiment of Part I (Sections III.A-E) and of a Mobertz-like design.

Writes a cohort in the raw-data contract of spec section 2 and, in a separate directory, the
truth (true parameters per run, the realised design, seeds). See docs/simulator.md for what is
modelled and where every parameter comes from.

Signal model of one pursuit run (all linear parts synthesised exactly in steady state; every
multisine sits on the DFT grid of the measurement window, Eq. 2):

    touch(t) = Q[ T(s) f_t(t) + H_BDFT(s) a(t) + H_cross(s) a(t) + r(t) ]

- ``f_t``: Table 1 target of the screen axis (mirror realisation = pursuit-run order mod 4).
- ``a``: logged cabin acceleration of the run's motion axis (Table 1 disturbance, 2nd derivative).
- ``T(s)``: closed-loop target response of the quasi-linear pursuit operator (Fig. 2), with
  feedforward, error feedback, visual delay, neuromuscular lag and screen latency.
- ``H_BDFT(s)``: Eq. 4 with the run's truth parameters; the *whole* path from logged
  acceleration to logged touch, i.e. closed-loop BDFT including the operator's error-feedback
  correction, motion-system delay, biomechanical delay and screen latency (their sum is tau).
- ``r``: remnant, Gaussian noise through a remnant filter and the closed-loop sensitivity.
- ``Q``: quantisation of the touch position to the pixel pitch (0.297 mm).

Units: time s, frequency rad/s, screen positions mm, acceleration m/s^2, G mm/(m/s^2).
"""

from __future__ import annotations

import copy
import json
import math
from concurrent.futures import ProcessPoolExecutor
from datetime import date, timedelta
from io import StringIO
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd

from . import io, models, signals

PARAMS = ("G", "omega", "zeta", "tau")
AXES = ("x", "y", "z")
SCREEN_AXES = ("y", "z")
MAIN_CHANNEL = {"x": "z", "y": "y", "z": "z"}
"""Screen axis with the strongest feedthrough of each motion axis (Table 5-2)."""

# --------------------------------------------------------------------------------------------
# Appendix B: per-run BDFT estimates of the identification session (Table B-1 .. B-18), the
# numbers of resources/paper/appendix_b_parameters.tsv (tests/test_simulate.py keeps the two
# identical; that file's README says how they were read). Columns: subject, run, G_HOR, G_VER,
# w_HOR, w_VER, z_HOR, z_VER, t_HOR, t_VER. NA marks entries that cannot be read (see
# APPENDIX_B_IMPUTATION). Subject 5: the table is damaged; two complete rows (runs 1 and 3)
# and two rows (runs 2 and 4) of which only the HOR gain (24.18, 20.81) and the integer part
# of the VER gain (15., 17.) can be read. Subject 8: no Run 1 in the source.
# --------------------------------------------------------------------------------------------
_APPENDIX_B = """\
1 1 28.97 25.62 5.08 4.88 0.67 0.77 0.10 0.06
1 2 33.86 21.05 4.79 5.41 0.78 0.86 0.10 0.06
1 3 22.30 32.25 5.47 4.60 0.55 1.00 0.09 0.07
1 4 24.57 17.28 4.99 7.08 0.67 1.03 0.10 0.09
2 1 25.74 31.41 6.46 4.93 0.59 0.83 0.08 0.06
2 2 34.68 23.60 6.29 6.77 0.72 1.16 0.09 0.09
2 3 24.75 22.23 6.89 6.05 0.70 1.07 0.09 0.07
2 4 34.17 23.15 5.83 6.48 0.82 1.38 0.09 0.08
3 1 32.85 21.08 6.09 6.99 0.91 1.21 0.10 0.09
3 2 29.69 20.56 6.16 5.82 0.81 0.82 0.10 0.06
3 3 24.18 16.69 6.78 8.11 0.81 1.23 0.09 0.09
3 4 21.46 16.47 6.79 7.16 0.83 0.96 0.11 0.09
4 1 35.00 18.74 7.34 7.26 0.78 0.96 0.11 0.07
4 2 31.59 18.14 7.44 8.82 0.67 1.02 0.11 0.08
4 3 35.00 16.43 7.16 8.23 0.67 0.86 0.10 0.08
4 4 31.08 18.44 7.76 8.60 0.72 0.96 0.11 0.09
5 1 19.62 14.39 9.07 15.00 0.92 1.53 0.09 0.11
5 2 24.18 NA NA NA NA NA NA NA
5 3 12.60 12.54 10.52 9.79 0.61 0.81 0.11 0.08
5 4 20.81 NA NA NA NA NA NA NA
6 1 24.76 12.54 5.82 7.77 0.90 1.23 0.07 0.07
6 2 25.12 15.08 7.12 6.20 1.24 0.79 0.08 0.05
6 3 25.67 13.63 6.16 8.96 0.90 1.38 0.07 0.08
6 4 33.14 12.97 5.79 7.07 1.19 1.06 0.07 0.06
7 1 34.69 29.31 6.31 6.00 0.74 1.12 0.10 0.07
7 2 35.00 22.04 6.26 7.44 0.76 1.09 0.11 0.08
7 3 34.68 22.66 6.30 7.05 0.71 0.93 0.10 0.07
7 4 35.00 25.91 6.22 6.32 0.83 1.04 0.11 0.06
8 1 NA NA NA NA NA NA NA NA
8 2 22.57 24.83 7.76 5.58 0.82 0.95 0.13 0.06
8 3 32.56 30.34 6.78 5.35 0.87 1.12 0.12 0.07
8 4 23.19 19.04 6.85 7.54 0.62 1.00 0.11 0.08
9 1 20.65 9.16 6.49 8.94 0.66 0.99 0.08 0.08
9 2 17.22 9.18 6.44 6.95 0.50 0.64 0.08 0.06
9 3 15.81 20.84 7.38 5.96 0.47 0.91 0.09 0.07
9 4 19.89 10.36 7.08 6.45 0.68 0.42 0.10 0.05
10 1 27.80 25.24 6.04 4.76 0.54 0.92 0.10 0.07
10 2 27.80 29.64 6.06 4.98 0.66 0.93 0.11 0.08
10 3 30.23 21.25 6.09 5.80 0.71 0.92 0.10 0.07
10 4 28.86 21.60 6.37 5.65 0.68 0.91 0.11 0.07
11 1 18.18 23.51 7.25 4.83 0.49 0.54 0.09 0.04
11 2 24.91 19.65 6.30 5.90 0.61 0.51 0.10 0.04
11 3 22.50 21.03 7.26 5.92 0.80 0.69 0.11 0.06
11 4 24.06 19.54 6.68 5.99 0.70 0.56 0.12 0.05
12 1 35.00 16.21 7.31 7.14 0.86 0.75 0.11 0.07
12 2 24.48 15.66 7.70 7.44 0.63 0.90 0.10 0.08
12 3 30.63 17.94 7.29 9.34 0.79 1.27 0.10 0.09
12 4 18.46 10.57 8.23 7.46 0.54 0.61 0.11 0.07
13 1 32.87 24.57 6.08 5.00 0.59 0.95 0.11 0.07
13 2 35.00 19.47 6.07 5.93 0.54 0.79 0.12 0.07
13 3 29.66 20.74 6.32 6.47 0.56 1.21 0.12 0.09
13 4 29.13 19.75 6.61 5.62 0.57 0.72 0.12 0.07
14 1 28.41 23.22 6.08 6.06 0.57 1.08 0.10 0.09
14 2 32.48 20.30 5.56 6.31 0.50 0.88 0.10 0.09
14 3 22.10 23.22 6.78 5.86 0.53 0.89 0.10 0.09
14 4 33.70 24.18 5.61 5.69 0.70 0.81 0.10 0.09
15 1 31.75 25.59 5.67 4.84 0.63 0.68 0.10 0.07
15 2 25.42 30.01 6.58 5.43 0.68 0.93 0.11 0.08
15 3 25.02 29.27 6.04 6.59 0.55 1.05 0.10 0.10
15 4 26.13 29.55 7.52 6.06 0.74 1.08 0.13 0.09
16 1 15.63 24.79 7.36 8.36 0.47 0.91 0.10 0.08
16 2 18.75 19.12 8.03 9.62 0.56 0.76 0.10 0.09
16 3 15.51 18.38 7.88 9.47 0.45 0.79 0.10 0.10
16 4 18.39 23.80 8.69 8.95 0.58 0.96 0.12 0.09
17 1 22.97 12.53 6.71 7.07 0.62 1.11 0.09 0.07
17 2 22.85 10.37 6.50 7.51 0.70 1.03 0.09 0.07
17 3 22.31 8.69 6.99 8.07 0.67 1.00 0.08 0.07
17 4 21.89 7.95 7.23 6.87 0.77 0.58 0.09 0.04
18 1 34.70 23.64 6.44 6.99 0.60 1.30 0.11 0.10
18 2 35.00 24.26 6.65 7.08 0.59 1.38 0.11 0.10
18 3 34.31 21.34 6.78 7.56 0.60 1.34 0.11 0.10
18 4 30.99 20.58 7.02 6.80 0.65 0.99 0.11 0.08
"""

APPENDIX_B_IMPUTATION = {
    "subject 5, runs 2 and 4": (
        "G_HOR as printed (24.18, 20.81); G_VER from the readable integer part plus half a unit "
        "(15.5, 17.5); omega, zeta, tau of both conditions: the mean of the participant's "
        "complete runs 1 and 3"
    ),
    "subject 8, run 1": "every parameter: the mean of the participant's runs 2-4",
}
_SUBJECT5_VER_GAIN = {2: 15.5, 4: 17.5}


def appendix_b(impute: bool = True) -> pd.DataFrame:
    """Appendix B as a long table: subject, run, condition (HOR/VER), G, omega, zeta, tau.

    With ``impute`` the damaged or missing entries of subjects 5 and 8 are filled in as
    described in :data:`APPENDIX_B_IMPUTATION`; the column ``imputed`` flags those rows.
    """
    cols = ["subject", "run", "G_HOR", "G_VER", "w_HOR", "w_VER", "z_HOR", "z_VER",
            "t_HOR", "t_VER"]
    wide = pd.read_csv(StringIO(_APPENDIX_B), sep=" ", names=cols, na_values="NA")
    rows = []
    for cond in ("HOR", "VER"):
        part = wide[["subject", "run"]].copy()
        part["condition"] = cond
        for p, short in zip(PARAMS, ("G", "w", "z", "t"), strict=True):
            part[p] = wide[f"{short}_{cond}"]
        rows.append(part)
    long = pd.concat(rows, ignore_index=True)
    long["imputed"] = long[list(PARAMS)].isna().any(axis=1)
    if impute:
        for (subject, cond), grp in long.groupby(["subject", "condition"]):
            complete = grp.dropna(subset=list(PARAMS))
            means = complete[list(PARAMS)].mean()
            for idx in grp.index[grp["imputed"]]:
                run = long.at[idx, "run"]
                for p in PARAMS:
                    if pd.isna(long.at[idx, p]):
                        value = means[p]
                        if subject == 5 and cond == "VER" and p == "G":
                            value = _SUBJECT5_VER_GAIN[run]
                        long.at[idx, p] = value
    return long.sort_values(["subject", "condition", "run"]).reset_index(drop=True)


def population_statistics(table: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per condition and parameter: mean, between-participant SD (of the participant means) and
    pooled within-participant SD of Appendix B (imputed rows excluded). Also the coefficients of
    variation ``cv_between`` and ``cv_within`` (SD / mean)."""
    table = appendix_b() if table is None else table
    table = table[~table["imputed"]]
    out = []
    for cond, grp in table.groupby("condition"):
        means = grp.groupby("subject")[list(PARAMS)].mean()
        within = grp.groupby("subject")[list(PARAMS)].var(ddof=1).mean() ** 0.5
        for p in PARAMS:
            m = float(grp[p].mean())
            out.append({"condition": cond, "parameter": p, "mean": m,
                        "sd_between": float(means[p].std(ddof=1)),
                        "sd_within": float(within[p]),
                        "cv_between": float(means[p].std(ddof=1)) / m,
                        "cv_within": float(within[p]) / m})
    return pd.DataFrame(out)


# --------------------------------------------------------------------------------------------
# Options
# --------------------------------------------------------------------------------------------

DEFAULTS: dict = {
    # Where the session-1 BDFT parameters come from: "appendix_b" (per-run values of the thesis;
    # participants beyond 18 and runs beyond 4 per condition are drawn from the population) or
    # "population" (every participant from a distribution fitted to Appendix B).
    "parameter_source": "appendix_b",
    "population": {
        "between_scale": 1.0,      # multiplies Appendix B's between-participant CV
        "within_scale": 1.0,       # multiplies Appendix B's pooled within-participant CV
        # G multiplier 1 + effect * (weight_kg - 78.45) / 12.70 (per SD of weight); 0 = none,
        # as the thesis found no relation (Table 4).
        "anthropometric_effect": 0.0,
    },
    # Session-1 measurement runs: Appendix B participant means exactly, the run-to-run
    # deviations from them times this factor. Appendix B's runs are themselves estimates (true
    # run-to-run change + the thesis' estimation noise), so their spread overstates the true
    # one; 1.0 = Appendix B as printed.
    "session1_within_scale": {"HOR": 1.0, "VER": 1.0},
    # Model mismatch: the true feedthrough is Eq. 4 times a lightly damped second (arm) mode
    # M(s) = (s^2 + 2 zeta_a (1 + a) w_a s + w_a^2) / (s^2 + 2 zeta_a w_a s + w_a^2): unity at
    # DC and at high frequency, a resonance peak of 1 + a at w_a. Per participant: w_a normal,
    # a log-normal (mean, CV). The run's truth is the Eq. 4 set closest to it (Eq. 5 cost).
    "mismatch": {
        "arm_mode_gain": 0.3,          # a: relative peak of the arm mode (0 = exactly Eq. 4)
        "arm_mode_gain_cv": 0.2,
        "arm_mode_omega_rad_s": 14.0,  # w_a: 2-2.5 Hz arm/hand mode (Venrooij et al. 2011)
        "arm_mode_omega_sd_rad_s": 1.0,
        "arm_mode_zeta": 0.15,
        # Session-1 measurement runs: solve for the Eq. 4 part so that the projection of the
        # true dynamics is the Appendix B run (True); False: Appendix B is the Eq. 4 part.
        "project_to_appendix_b": True,
    },
    "session2": {
        "within_scale": 0.85,      # run-to-run spread on day 2, times Appendix B's within CV
        # per-condition factor on within_scale (Appendix B's VER within CVs are larger)
        "within_condition_scale": {"HOR": 1.0, "VER": 0.69},
        "gain_change_mean": -0.06,  # mean relative change of G from day 1 to day 2 (Fig. 15)
        "gain_change_sd": 0.08,    # between-participant SD of that change
        # day-2 participant mean moves this fraction of the way from the participant's
        # session-1 mean towards the Appendix B population mean (regression to the mean;
        # Fig. 15: subject 18, the largest HOR gain, changed most); 0 = none
        "shrink_to_population": {"HOR": 0.25, "VER": 0.2},
        # participant-specific relative change of G (Fig. 15: subject 18 much less in HOR)
        "gain_change_override": {"sub-18": {"HOR": -0.27}},
    },
    "cross_axis_gain": 0.3,        # G of the off-axis screen input relative to the main one
    "surge": {                     # Mobertz-like design only (axis x)
        "ver_gain_ratio": 0.6,     # surge -> vertical input: G relative to heave -> vertical
        "hor_gain_ratio": 0.35,    # surge -> horizontal input: G relative to sway -> horizontal
    },
    "days_between_sessions": [3, 14],
    "first_session_date": "2020-01-13",
    "participants": {
        "age_mean": 27.0, "age_sd": 4.77, "height_mean": 179.71, "height_sd": 7.32,
        "weight_mean": 78.45, "weight_sd": 12.70, "touch_years_mean": 9.10,
        "touch_years_sd": 2.45, "female_fraction": 3 / 18, "left_fraction": 1 / 18,
    },
    "apparatus": {
        "sampling_frequency": 100,
        "run_duration_s": 90.0,
        "pixel_pitch_mm": 0.297,
        "screen_px": [1024, 768],      # Iiyama ProLite TF1534MC: touches are clipped to it
        "motion_delay_s": 0.030,       # SRS motion-system delay (Berkouwer et al. 2005)
        "drag_latency_rest_s": 0.080,  # Fig. 9: drag latency at (near) zero finger speed
        "drag_latency_fast_s": 0.070,  # Fig. 9: at and above the saturation speed
        "drag_latency_speed_mm_s": 250.0,  # finger speed at which the latency reaches fast
        "pursuit_latency_s": 0.073,    # Fig. 9 at the mean pursuit target speed
    },
    "operator": {
        "visual_delay_s": 0.25,        # McRuer & Jex 1967; 0.2-0.3 s
        "visual_delay_sd_s": 0.02,
        "crossover_rad_s": 2.5,        # error-loop crossover (McRuer & Jex 1967)
        "crossover_sd_rad_s": 0.3,
        "lag_time_constant_s": 1.0,    # T_L of the lag equaliser K/(T_L s + 1), Y_c = K
        "feedforward_gain": 0.8,       # pursuit feedforward (Drop et al. 2013)
        "feedforward_delay_s": 0.0,    # predictable target: anticipation cancels the delay
        "nms_omega_rad_s": 10.5,       # neuromuscular system (Pool et al. 2008; Zaal 2009)
        "nms_zeta": 0.35,
        "remnant_rms_mm": 5.8,         # rms of the remnant in the logged input (calibrated)
        "remnant_axis_scale": {"y": 1.0, "z": 0.569},  # vertical relative (3.3 mm; calibrated)
        "remnant_rms_cv": 0.15,        # between-participant CV of the remnant rms
        "remnant_break_rad_s": 10.0,   # remnant filter 1/(s/w_r + 1) (Levison et al. 1969)
        "remnant_run_cv": 0.0,         # run-to-run CV of the remnant rms around the participant's
        # remnant level per participant and screen axis: x (G1 / G_pop)^exponent, G1 the
        # participant's session-1 mean gain of the axis' condition (y: HOR, z: VER), G_pop the
        # Appendix B mean; 0 = the same level for everyone, 1 = remnant-to-BDFT ratio alike
        "remnant_gain_exponent": {"y": 1.0, "z": 0.0},
        # speed-dependent drag latency in the pursuit task (Fig. 9, L(v) of the apparatus):
        # the registered touch is the finger at t - (L(v(t)) - mean L); False = constant latency
        "pursuit_latency_nonlinear": True,
    },
    "step": {
        "reaction_time_s": [0.25, 0.40],
        "movement_time_s": [0.75, 1.10],  # reach + reaction 1.0-1.5 s (Section III.A.2)
        "overshoot_fraction": 0.03,    # of the jump; Fig. 16: small overshoot
        "overshoot_sd": 0.015,
        "overshoot_time_s": 0.20,
        "aim_sd_mm": 1.8,              # per-dwell endpoint offset
        "drift_sd_mm": 1.4,            # Ornstein-Uhlenbeck drift during the hold
        "drift_time_s": 1.0,
        "tremor_sd_mm": 0.15,          # 8-12 Hz physiological tremor
        "axis_scale": {"y": 1.2, "z": 0.5},  # vertical hold steadier than horizontal
        # Hold feedthrough: own, much lower gain relative to the pursuit G and other dynamics
        # (pressed and rolled fingertip, Discussion). Calibrated to Fig. 17-18.
        "hold_gain_ratio": {"HOR": 0.15, "VER": 0.085},
        "hold_omega_rad_s": 9.0,
        "hold_zeta": 0.9,
        "hold_blend_time_s": 0.3,      # pursuit-like feedthrough fades into the hold one
    },
    "gzip_level": 1,
    "n_jobs": 1,
}

DESIGNS = ("khoshnewiszadeh2020", "mobertz2017")

TRUTH_DEFINITION = (
    "The true feedthrough of a run is Eq. 4 (columns eq4_part_*) times a lightly damped arm "
    "mode (arm_mode_*); it is not exactly Eq. 4. The truth G, omega, zeta, tau of "
    "run_parameters.tsv is the Eq. 4 parameter set closest to the true dynamics under the Eq. 5 "
    "cost at the ten disturbance lines (projection_eq5_cost is that cost). For session-1 "
    "measurement runs the Eq. 4 part is solved for so that this projection is the Appendix B "
    "run. true_frf.tsv holds the true dynamics themselves (H_re, H_im at every line k, omega "
    "[rad/s]) of every run and screen input, and as the screen registers them "
    "(H_registered_re, H_registered_im): the speed-dependent drag latency gives a small "
    "feedthrough component a delay that differs from the run's mean latency by "
    "registration_delay_shift_s (run_parameters.tsv; 0 where the latency is constant), and a "
    "noise-free FRF converges to the registered dynamics. The validation's pseudo-true "
    "parameters (validation/recovery.tsv) are the Eq. 4 set that minimises the Eq. 5 cost of "
    "the registered dynamics in expectation over the run's FRF noise: what the estimator "
    "targets, and what its standard errors are checked against.")

TRUTH_README = f"""# Simulator truth (read only by validation rules)

- `run_parameters.tsv`: one row per run and screen input; G, omega, zeta, tau are the truth.
- `true_frf.tsv`: the true feedthrough at the disturbance lines (mm/(m/s^2)).
- `design.tsv`, `participants.tsv`, `simulation.json` (seed and every option).

{TRUTH_DEFINITION}
The registered touch also carries what no linear model describes: the speed-dependent drag
latency (Fig. 9) in pursuit and step runs, quantisation and the screen edge.
"""


def resolve_options(overrides: dict | None) -> dict:
    """DEFAULTS deep-updated with ``overrides``; an unknown key raises ``ValueError``."""
    options = copy.deepcopy(DEFAULTS)

    def merge(base: dict, new: dict, path: str) -> None:
        for key, value in new.items():
            where = f"{path}.{key}" if path else key
            if key not in base:
                raise ValueError(
                    f"unknown simulator option {where!r}; known at this level: {sorted(base)}")
            if isinstance(base[key], dict) and key not in ("gain_change_override",):
                if not isinstance(value, dict):
                    raise ValueError(f"simulator option {where!r} must be a mapping")
                merge(base[key], value, where)
            else:
                base[key] = copy.deepcopy(value)

    merge(options, overrides or {}, "")
    if options["parameter_source"] not in ("appendix_b", "population"):
        raise ValueError("simulator option parameter_source must be appendix_b or population")
    return options


# --------------------------------------------------------------------------------------------
# Participants and design
# --------------------------------------------------------------------------------------------


def _rng(seed: int, *keys: int) -> np.random.Generator:
    """Independent generator for one entity: adding a participant changes no other's draws."""
    return np.random.default_rng([int(seed), *map(int, keys)])


def participant_ids(n: int) -> list[str]:
    """sub-01 .. sub-NN (the naming the DAG expects)."""
    return [f"sub-{i:02d}" for i in range(1, n + 1)]


def _standardise(x: np.ndarray, mean: float, sd: float) -> np.ndarray:
    """Shift and scale a sample to exactly ``mean`` and ``sd`` (n >= 3), else plain draws."""
    if x.size < 3:
        return mean + sd * x
    return mean + sd * (x - x.mean()) / x.std(ddof=1)


def draw_participants(n: int, seed: int, opts: dict) -> pd.DataFrame:
    """participants.tsv (Section III.D): age, sex, height, weight, handedness, touchscreen years.

    Drawn normal and standardised to the reported means and SDs; 3/18 female and 1/18
    left-handed (at least one of each for n >= 18). BMI = weight / height^2 follows.
    """
    p = opts["participants"]
    rng = _rng(seed, 0)
    z = rng.standard_normal((4, n))
    n_female = int(round(p["female_fraction"] * n))
    n_left = max(int(round(p["left_fraction"] * n)), 1 if n >= 18 else 0)
    sex = np.array(["M"] * n, dtype=object)
    sex[rng.permutation(n)[:n_female]] = "F"
    hand = np.array(["R"] * n, dtype=object)
    hand[rng.permutation(n)[:n_left]] = "L"
    height = np.round(_standardise(z[1], p["height_mean"], p["height_sd"]), 0)
    weight = np.round(_standardise(z[2], p["weight_mean"], p["weight_sd"]), 1)
    df = pd.DataFrame({
        "participant_id": participant_ids(n),
        "age": np.round(_standardise(z[0], p["age_mean"], p["age_sd"])).astype(int),
        "sex": sex,
        "height_cm": height,
        "weight_kg": weight,
        "handedness": hand,
        "touchscreen_years": np.clip(
            np.round(_standardise(z[3], p["touch_years_mean"], p["touch_years_sd"])), 0, None
        ).astype(int),
    })
    df["bmi"] = np.round(df["weight_kg"] / (df["height_cm"] / 100.0) ** 2, 2)
    return df


WILLIAMS_6 = (
    (0, 1, 5, 2, 4, 3), (1, 2, 0, 3, 5, 4), (2, 3, 1, 4, 0, 5),
    (3, 4, 2, 5, 1, 0), (4, 5, 3, 0, 2, 1), (5, 0, 4, 1, 3, 2),
)
"""Balanced (Williams) Latin square of six conditions: every condition follows every other once."""


def williams_square(n: int) -> list[list[int]]:
    """Balanced Latin square of ``n`` treatments (Williams 1949); for odd n, 2n rows."""
    first = [0]
    lo, hi = 1, n - 1
    for i in range(1, n):
        if i % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def build_design(design: str, n_participants: int, seed: int, runs_per_condition: int | None,
                 evaluation_session: bool, sessions: dict) -> pd.DataFrame:
    """The realised run order of every participant (Fig. 10; Chapter 5 for mobertz2017).

    Columns: participant_id, session, run (order in the session, from 1), task, axis
    (x/y/z/none), training, realisation (pursuit target mirror 0-3, or step sequence seed).
    """
    if design not in DESIGNS:
        raise ValueError(f"unknown design {design!r}; known: {DESIGNS}")
    ses1, ses2 = sessions["identification"], sessions["evaluation"]
    rows = []
    for p_index, pid in enumerate(participant_ids(n_participants), start=1):
        rng = _rng(seed, p_index, 1)
        if design == "khoshnewiszadeh2020":
            reps = runs_per_condition or 4
            s1 = [("pursuit", a, True) for a in rng.permutation(["y"] * 4 + ["z"] * 4)]
            s1 += [("pursuit", a, False) for a in rng.permutation(["y"] * reps + ["z"] * reps)]
            eval_axes = ["y", "z", "none"]
        else:
            reps = runs_per_condition or 8
            s1 = [("pursuit", "none", True), ("pursuit", "none", True)]
            square = williams_square(3)
            offset = int(rng.integers(len(square)))
            for rep in range(reps):
                order = square[(offset + rep) % len(square)]
                s1 += [("pursuit", AXES[i], False) for i in order]
            eval_axes = ["x", "y", "z", "none"]
        plan = [(ses1, s1)]
        if evaluation_session:
            conds = [(task, a) for task in ("pursuit", "step") for a in eval_axes]
            square = williams_square(len(conds))
            row0 = (p_index - 1) % len(square)
            s2 = [("pursuit", "none", True), ("step", "none", True)]
            for rep in range(runs_per_condition or 4):
                s2 += [(*conds[i], False) for i in square[(row0 + rep) % len(square)]]
            plan.append((ses2, s2))
        for session, runs in plan:
            n_pursuit = 0
            for order, (task, axis, training) in enumerate(runs, start=1):
                realisation = n_pursuit % 4 if task == "pursuit" else order
                n_pursuit += task == "pursuit"
                rows.append({"participant_id": pid, "session": session, "run": order,
                             "task": task, "axis": str(axis), "training": bool(training),
                             "realisation": int(realisation)})
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------------------------
# BDFT truth
# --------------------------------------------------------------------------------------------


def _lognormal(rng, mean, cv, size=None):
    """Positive draw with the given mean and coefficient of variation (log-normal)."""
    s2 = np.log1p(np.square(cv))
    return np.asarray(mean) * np.exp(rng.normal(-s2 / 2, np.sqrt(s2), size))


def participant_parameters(p_index: int, seed: int, opts: dict, weight_z: float,
                           stats: pd.DataFrame, source_table: pd.DataFrame) -> dict:
    """Session-1 per-run parameters of one participant: {condition: DataFrame of runs 1..}.

    From Appendix B (subject = participant index) when the source is ``appendix_b`` and the
    participant exists there; else drawn: participant mean ~ log-normal around the Appendix B
    mean with the between-participant CV, runs around it with the within CV. The optional
    anthropometric effect multiplies G by 1 + effect * z(weight).
    """
    rng = _rng(seed, p_index, 2)
    pop = opts["population"]
    out = {}
    for cond in ("HOR", "VER"):
        st = stats[stats["condition"] == cond].set_index("parameter")
        rows = source_table[(source_table["subject"] == p_index)
                            & (source_table["condition"] == cond)]
        if opts["parameter_source"] == "appendix_b" and len(rows):
            runs = rows[list(PARAMS)].reset_index(drop=True)
            lam = float(opts["session1_within_scale"].get(cond, 1.0))
            if lam != 1.0:  # shrink the run deviations around the participant's mean
                runs = runs.mean() + lam * (runs - runs.mean())
        else:
            mean = {p: float(_lognormal(rng, st.at[p, "mean"],
                                        st.at[p, "cv_between"] * pop["between_scale"]))
                    for p in PARAMS}
            runs = pd.DataFrame({p: _lognormal(rng, mean[p],
                                               st.at[p, "cv_within"] * pop["within_scale"], 4)
                                 for p in PARAMS})
        runs["G"] = runs["G"] * max(1.0 + pop["anthropometric_effect"] * weight_z, 0.05)
        out[cond] = runs
    return out


def _draw_run(rng, mean: dict, cv_within: dict, gain_factor: float = 1.0) -> dict:
    """One run of :func:`draw_runs` as a dict (the same draws, in the same order)."""
    run = {p: float(_lognormal(rng, mean[p], cv_within[p], 1)[0]) for p in PARAMS}
    run["G"] *= gain_factor
    return run


def draw_runs(rng, mean: dict, cv_within: dict, n: int, gain_factor: float = 1.0) -> pd.DataFrame:
    """``n`` runs around a participant mean (log-normal, within CV); G times ``gain_factor``."""
    df = pd.DataFrame({p: _lognormal(rng, mean[p], cv_within[p], n) for p in PARAMS})
    df["G"] *= gain_factor
    return df


# --------------------------------------------------------------------------------------------
# Model mismatch: true dynamics and their Eq. 4 projection (the run's truth)
# --------------------------------------------------------------------------------------------

EQ4_LOWER = np.array([0.0, 0.0, 0.0, 0.0])
EQ4_UPPER = np.array([35.0, 15.0, 2.0, 2.0])
"""Table 2 limits of Eq. 4 (G, omega, zeta, tau): the projection stays inside them."""


def arm_mode_response(omega, gain: float, omega_a: float, zeta_a: float) -> np.ndarray:
    """Second, lightly damped (arm) mode as a factor on Eq. 4 [-] at ``omega`` [rad/s].

    M(j w) = (s^2 + 2 zeta_a (1 + a) w_a s + w_a^2) / (s^2 + 2 zeta_a w_a s + w_a^2), s = j w:
    1 at DC and at high frequency, a resonance with |M| = 1 + a at w_a [rad/s] (a = ``gain``).
    """
    s = 1j * np.asarray(omega, dtype=float)
    den = s**2 + 2 * zeta_a * omega_a * s + omega_a**2
    return (den + 2 * zeta_a * gain * omega_a * s) / den


def true_response(omega, eq4: dict, mode: dict | None) -> np.ndarray:
    """True feedthrough H(j w) [mm/(m/s^2)]: Eq. 4 with ``eq4`` times the arm mode ``mode``
    (keys gain, omega, zeta; None or gain 0 = exactly Eq. 4)."""
    H = models.gain_msd_delay_response(omega, *(eq4[p] for p in PARAMS))
    if mode and mode["gain"]:
        H = H * arm_mode_response(omega, mode["gain"], mode["omega"], mode["zeta"])
    return H


def eq5_cost(H_true: np.ndarray, H_model: np.ndarray) -> float:
    """Eq. 5: J = sum_k |(H_true - H_model) / H_true| over the lines [-]."""
    return float(np.sum(np.abs((H_true - H_model) / H_true)))


def true_responses(omega, X: np.ndarray, modes: np.ndarray | None) -> np.ndarray:
    """True feedthrough of many runs at once [mm/(m/s^2)], shape (B, K).

    Row b: Eq. 4 with the parameters ``X[b]`` (G, omega, zeta, tau) times the arm mode
    ``modes[b]`` (gain a, omega_a [rad/s], zeta_a; a = 0 or ``modes`` None: exactly Eq. 4), at
    the K frequencies ``omega`` [rad/s]. The batched form of :func:`true_response`.
    """
    omega = np.asarray(omega, dtype=float)
    H, _ = models.batch_response("gain_msd_delay", np.asarray(X, dtype=float), omega, jac=False)
    if modes is not None:
        modes = np.asarray(modes, dtype=float)
        M = arm_mode_response(omega[None, :], modes[:, :1], modes[:, 1:2], modes[:, 2:3])
        H = np.where(modes[:, :1] != 0, H * M, H)
    return H


def _relative_errors(omega, H_true: np.ndarray, X: np.ndarray, jac: bool = True):
    """Eq. 5's relative errors e_k = (H_true - H_Eq4(X)) / H_true [-], shape (B, K), and, with
    ``jac``, their derivatives de_k/dX, shape (B, 4, K) (complex, per unit of G, omega, zeta,
    tau)."""
    H, dH = models.batch_response("gain_msd_delay", X, omega, jac=jac)
    e = 1.0 - H / H_true
    if not jac:
        return e, None
    return e, np.ascontiguousarray(np.moveaxis(-dH / H_true[:, :, None], 2, 1))


def _weighted_least_squares(omega, H_true: np.ndarray, W: np.ndarray, X0: np.ndarray,
                            scale: np.ndarray, max_iter: int = 100, xtol: float = 1e-12
                            ) -> np.ndarray:
    """Batched bounded Levenberg-Marquardt: row b minimises sum_k W_bk^2 |e_bk(x)|^2 [-].

    ``e`` the relative errors of :func:`_relative_errors`, ``W`` (B, K) weights [-], from ``X0``
    (B, 4) inside the Table 2 limits :data:`EQ4_LOWER`, :data:`EQ4_UPPER`. Steps solve
    (A + lambda diag(A)) d = -g in the variables x / ``scale`` (Marquardt's scaling, ``scale``
    in the units of x, as scipy's ``x_scale``); a parameter at a limit whose gradient points
    out of the box is held there (projected step), the step is clipped to the box, and a
    step is taken only if it lowers the cost. A row stops when its accepted step is below
    ``xtol`` in scaled units or lambda exceeds 1e10 (no lower cost within machine precision).
    Only elementwise operations, sums over the last axis and per-matrix LAPACK solves: a
    row's result does not depend on the other rows of the batch.
    """
    X = np.array(X0, dtype=float)
    B, P = X.shape
    W2 = np.asarray(W, dtype=float) ** 2

    def terms(x, rows):
        e, J = _relative_errors(omega, H_true[rows], x)
        w2 = W2[rows]
        cost = np.sum(w2 * (e.real**2 + e.imag**2), axis=-1)
        Jw = J * w2[:, None, :]
        grad = np.sum((e.conj()[:, None, :] * Jw).real, axis=-1)
        hess = np.sum((J.conj()[:, :, None, :] * Jw[:, None, :, :]).real, axis=-1)
        return cost, grad, hess

    rows = np.arange(B)
    cost, grad, hess = terms(X, rows)
    lam = np.full(B, 1e-3)
    live = np.ones(B, dtype=bool)
    eye = np.eye(P, dtype=bool)
    for _ in range(max_iter):
        idx = np.flatnonzero(live)
        if idx.size == 0:
            break
        x, g, D = X[idx], grad[idx], scale[idx]
        held = ((x <= EQ4_LOWER) & (g > 0)) | ((x >= EQ4_UPPER) & (g < 0))
        A = hess[idx] * (D[:, :, None] * D[:, None, :])
        A = A + (lam[idx, None] * np.einsum("bii->bi", A))[:, :, None] * eye
        free = ~held
        A = np.where(free[:, :, None] & free[:, None, :], A, eye)
        step = -np.linalg.solve(A, np.where(free, g * D, 0.0)[:, :, None])[:, :, 0] * D
        x_new = np.clip(x + step, EQ4_LOWER, EQ4_UPPER)
        c_new, g_new, h_new = terms(x_new, idx)
        ok = c_new < cost[idx]
        take = idx[ok]
        X[take], cost[take], grad[take], hess[take] = x_new[ok], c_new[ok], g_new[ok], h_new[ok]
        lam[take] = np.maximum(lam[take] / 5.0, 1e-12)
        lam[idx[~ok]] *= 10.0
        moved = np.max(np.abs(x_new - x) / D, axis=1)
        live[idx[(ok & (moved < xtol)) | (lam[idx] > 1e10)]] = False
    return X


def eq4_projections(omega, H_true: np.ndarray, starts: np.ndarray, iterations: int = 12
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The Eq. 4 parameters closest to each row of ``H_true`` under the Eq. 5 cost, at once.

    ``H_true`` (B, K) [mm/(m/s^2)] at the K lines ``omega`` [rad/s], ``starts`` (B, 4) (G,
    omega, zeta, tau). Per row: least squares on the relative error e_k (the smooth version
    of Eq. 5) from the start, then iteratively reweighted least squares for Eq. 5 itself,
    J = sum_k |e_k|: weights 1/sqrt(|e_k|), each weighted problem solved to convergence by
    :func:`_weighted_least_squares` (a quadratic majoriser of J, so J never increases), until
    J improves by less than 1e-7 relative, falls below 1e-9 (an exact Eq. 4 response) or
    ``iterations`` problems are solved; the iterate of lowest J is returned. Within the Table 2
    limits. Returns the parameters (B, 4) and their Eq. 5 cost J (B,) [-].
    """
    omega = np.asarray(omega, dtype=float)
    H_true = np.atleast_2d(np.asarray(H_true, dtype=complex))
    X = np.clip(np.atleast_2d(np.asarray(starts, dtype=float)), EQ4_LOWER + 1e-9,
                EQ4_UPPER - 1e-9)
    B = X.shape[0]
    W = np.ones(H_true.shape)
    best, best_cost = X.copy(), np.full(B, np.inf)
    live = np.ones(B, dtype=bool)
    for _ in range(iterations):
        idx = np.flatnonzero(live)
        if idx.size == 0:
            break
        x = _weighted_least_squares(omega, H_true[idx], W[idx], X[idx],
                                    np.abs(X[idx]) + 1e-3)
        X[idx] = x
        e = np.abs(_relative_errors(omega, H_true[idx], x, jac=False)[0])
        cost = np.sum(e, axis=-1)
        improved = cost < best_cost[idx] * (1.0 - 1e-7)
        better = cost < best_cost[idx]
        best[idx[better]], best_cost[idx[better]] = x[better], cost[better]
        live[idx[~improved | (cost < 1e-9)]] = False
        W[idx] = 1.0 / np.sqrt(np.maximum(e, 1e-8))
    return best, best_cost


def eq4_projection(omega, H_true: np.ndarray, start: dict, iterations: int = 12) -> dict:
    """The Eq. 4 parameters closest to ``H_true`` at ``omega`` [rad/s] under the Eq. 5 cost.

    One row of :func:`eq4_projections` (relative-error least squares from ``start``, then
    iteratively reweighted least squares on Eq. 5; within the Table 2 limits). For an exact
    Eq. 4 response it returns its own parameters (cost 0). Returns G, omega, zeta, tau and
    ``eq5_cost``.
    """
    X, cost = eq4_projections(omega, np.asarray(H_true)[None, :],
                              np.array([[float(start[p]) for p in PARAMS]]), iterations)
    return {**dict(zip(PARAMS, map(float, X[0]), strict=True)), "eq5_cost": float(cost[0])}


def _lstsq_rows(J: np.ndarray, f: np.ndarray, rcond: float = 1e-10) -> np.ndarray:
    """Minimum-norm least-squares solutions of J_b d = f_b for a stack of square matrices J
    (B, n, n) (singular values below ``rcond`` times the largest treated as zero, as
    ``numpy.linalg.lstsq``)."""
    U, s, Vt = np.linalg.svd(J)
    inv = np.where(s > rcond * s[:, :1], 1.0 / np.where(s > 0, s, 1.0), 0.0)
    Utf = np.sum(np.swapaxes(U, 1, 2) * f[:, None, :], axis=-1)
    return np.sum(np.swapaxes(Vt, 1, 2) * (inv * Utf)[:, None, :], axis=-1)


def eq4_parts_for_projection(omega, targets: np.ndarray, modes: np.ndarray,
                             iterations: int = 8, tol: float = 1e-7
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 4 parts whose true responses (times the arm modes) project onto ``targets`` (Eq. 5).

    ``targets`` (B, 4) (G, omega, zeta, tau), ``modes`` (B, 3) (gain a, omega_a [rad/s],
    zeta_a). Solves projection(x) = target per row by the chord method: the Jacobian of the
    projection from forward differences at the target (step 1e-4 relative, backward at an
    upper limit such as G = 35; the four perturbed projections of every row in one batch),
    then Newton steps with it (minimum-norm least squares: a parameter held at a Table 2 limit
    by the projection has a zero row), clipped to the limits, until the relative residual is
    below ``tol`` or after ``iterations`` steps. Every projection starts from the target.
    Returns the Eq. 4 parts (B, 4), the projections of their true responses (B, 4, the
    run's truth) and the Eq. 5 costs of those projections (B,).
    """
    omega = np.asarray(omega, dtype=float)
    t = np.atleast_2d(np.asarray(targets, dtype=float))
    modes = np.atleast_2d(np.asarray(modes, dtype=float))
    B, P = t.shape
    lo, hi = EQ4_LOWER + 1e-6, EQ4_UPPER

    def project(x, rows):
        return eq4_projections(omega, true_responses(omega, x, modes[rows]), t[rows])

    h = 1e-4 * np.maximum(np.abs(t), 1e-3)
    h = np.where(t + h > hi, -h, h)
    # the target and its four perturbations, every row in one batch
    X5 = np.concatenate([t] + [t + h * np.eye(P)[i] for i in range(P)])
    proj5, cost5 = project(X5, np.tile(np.arange(B), P + 1))
    proj, cost = proj5[:B].copy(), cost5[:B].copy()
    f = proj - t
    J = np.stack([(proj5[(i + 1) * B:(i + 2) * B] - t - f) / h[:, i:i + 1] for i in range(P)],
                 axis=2)
    x = t.copy()
    live = np.ones(B, dtype=bool)
    for _ in range(iterations):
        live &= np.max(np.abs(f) / np.maximum(np.abs(t), 1e-6), axis=1) >= tol
        idx = np.flatnonzero(live)
        if idx.size == 0:
            break
        x[idx] = np.clip(x[idx] - _lstsq_rows(J[idx], f[idx]), lo, hi)
        proj[idx], cost[idx] = project(x[idx], idx)
        f[idx] = proj[idx] - t[idx]
    return x, proj, cost


def eq4_part_for_projection(omega, target: dict, mode: dict | None,
                            iterations: int = 8, tol: float = 1e-7) -> dict:
    """Eq. 4 part whose true response (times ``mode``) projects onto ``target`` (Eq. 5).

    One row of :func:`eq4_parts_for_projection`; without an arm mode the target itself. Used
    for the session-1 runs so that their truth stays Appendix B although the dynamics are not
    Eq. 4.
    """
    if not mode or not mode["gain"]:
        return dict(target)
    x, _, _ = eq4_parts_for_projection(
        omega, np.array([[float(target[p]) for p in PARAMS]]),
        np.array([[mode["gain"], mode["omega"], mode["zeta"]]]), iterations, tol)
    return dict(zip(PARAMS, map(float, x[0]), strict=True))


def participant_arm_mode(rng, mm: dict) -> dict:
    """One participant's arm mode (gain a log-normal, omega normal, zeta fixed)."""
    gain = float(_lognormal(rng, mm["arm_mode_gain"], mm["arm_mode_gain_cv"])) \
        if mm["arm_mode_gain"] > 0 else 0.0
    omega = float(max(rng.normal(mm["arm_mode_omega_rad_s"], mm["arm_mode_omega_sd_rad_s"]), 1.0))
    return {"gain": gain, "omega": omega, "zeta": float(mm["arm_mode_zeta"])}


def remnant_axis_level(op: dict, axis: str, gain_participant: float, gain_population: float
                       ) -> float:
    """Remnant rms of a screen axis relative to ``operator.remnant_rms_mm`` [-].

    remnant_axis_scale[axis] * (G1 / G_pop)^remnant_gain_exponent: G1 the participant's
    session-1 mean gain [mm/(m/s^2)] of the axis' condition, G_pop the Appendix B mean. With
    exponent 1 the remnant-to-BDFT ratio at the disturbance lines is about the same for every
    participant (remnant level per participant; Levison et al. 1969 model the remnant as noise
    whose power scales with the power of the signals the operator acts on).
    """
    level = float(op["remnant_axis_scale"][axis])
    beta = float((op.get("remnant_gain_exponent") or {}).get(axis, 0.0))
    if beta and gain_participant > 0 and gain_population > 0:
        level *= (gain_participant / gain_population) ** beta
    return level


def drag_latency_jitter(u_y: np.ndarray, u_z: np.ndarray, fs: float, app: dict) -> np.ndarray:
    """Fluctuation of the speed-dependent drag latency around its run mean [s] (Fig. 9).

    Finger speed v = |(du_y/dt, du_z/dt)| [mm/s] of the (unregistered) finger path; the
    latency L(v) of :func:`drag_latency` minus its mean over the run (the mean is part of the
    run's total delay tau).
    """
    speed = np.hypot(np.gradient(u_y) * fs, np.gradient(u_z) * fs)
    lat = drag_latency(speed, app)
    return lat - lat.mean()


# --------------------------------------------------------------------------------------------
# Operator (Fig. 2), apparatus, synthesis
# --------------------------------------------------------------------------------------------


def drag_latency_slope(speed_mm_s: np.ndarray, app: dict) -> np.ndarray:
    """dL/dv of :func:`drag_latency` [s/(mm/s)]: negative below the saturation speed, 0 above."""
    slope = -(app["drag_latency_rest_s"] - app["drag_latency_fast_s"]) \
        / app["drag_latency_speed_mm_s"]
    return np.where(np.asarray(speed_mm_s) < app["drag_latency_speed_mm_s"], slope, 0.0)


def registration_delay_shift(u_y: np.ndarray, u_z: np.ndarray, fs: float, app: dict,
                             axis: str) -> float:
    """Delay change kappa [s] that the speed-dependent registration gives a small component.

    The screen registers the finger path u at r(t) = u(t - d(t)), d = L(v) - mean L (Fig. 9,
    :func:`drag_latency_jitter`), v = |u'| [mm/s]. A small addition du on screen axis a (the
    feedthrough) changes v by u_a' du_a' / v, so to first order
    dr_a = du_a - (d + L'(v) u_a'^2 / v) du_a'. Averaged over the measurement window (mean d =
    0), the best linear approximation from du_a to dr_a is 1 - j w kappa ~ exp(-j w kappa),
    kappa = mean(L'(v) u_a'^2 / v): negative, because L falls with speed, so the feedthrough
    sees a shorter delay than the mean latency that tau includes (about -2.7 ms in HOR and
    -1.8 ms in VER on the default cohort). ``u_y``, ``u_z`` the unregistered path [mm] at
    ``fs`` [Hz] over the measurement window.
    """
    v_y, v_z = np.gradient(u_y) * fs, np.gradient(u_z) * fs
    speed = np.hypot(v_y, v_z)
    along = {"y": v_y, "z": v_z}[axis]
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.where(speed > 0, drag_latency_slope(speed, app) * along**2 / speed, 0.0)
    return float(np.mean(term))


def registered_response(omega, H_true: np.ndarray, shift_s: float) -> np.ndarray:
    """The true feedthrough as the screen registers it: H e^{-j w kappa} [mm/(m/s^2)].

    The best linear approximation of acceleration -> registered touch at ``omega`` [rad/s]
    (:func:`registration_delay_shift` gives kappa [s]); what a noise-free FRF converges to.
    """
    return np.asarray(H_true) * np.exp(-1j * np.asarray(omega, dtype=float) * shift_s)


def nms_response(omega, omega_nms: float, zeta_nms: float) -> np.ndarray:
    """Neuromuscular lag H_nms = w^2 / (s^2 + 2 zeta w s + w^2) at ``omega`` [rad/s]."""
    s = 1j * np.asarray(omega, dtype=float)
    return omega_nms**2 / (s**2 + 2 * zeta_nms * omega_nms * s + omega_nms**2)


def operator_loop(omega, op: dict, latency_s: float) -> dict[str, np.ndarray]:
    """Closed-loop responses of the quasi-linear pursuit operator (Fig. 2) at ``omega``.

    Error path H_e = K_e e^{-s tau_v} / (T_L s + 1) H_nms, with K_e such that |H_e| = 1 at the
    crossover frequency (crossover model, McRuer & Jex 1967); feedforward
    H_ff = K_ff e^{-s tau_ff} H_nms; the operator sees the registered touch, delayed by the
    screen latency L: loop L(s) = e^{-sL} H_e. Returns ``target`` T = e^{-sL}(H_ff+H_e)/(1+L(s)),
    ``sensitivity`` S = e^{-sL}/(1+L(s)) (what an operator-output noise becomes in the log) and
    ``loop``.
    """
    w = np.asarray(omega, dtype=float)
    s = 1j * w
    wc = op["crossover_rad_s"]
    TL = op["lag_time_constant_s"]
    K = abs(1j * wc * TL + 1) / abs(nms_response(wc, op["nms_omega_rad_s"], op["nms_zeta"]))
    nms = nms_response(w, op["nms_omega_rad_s"], op["nms_zeta"])
    He = K * np.exp(-s * op["visual_delay_s"]) / (TL * s + 1) * nms
    Hff = op["feedforward_gain"] * np.exp(-s * op["feedforward_delay_s"]) * nms
    lat = np.exp(-s * latency_s)
    loop = lat * He
    return {"target": lat * (Hff + He) / (1 + loop), "sensitivity": lat / (1 + loop),
            "loop": loop}


def line_phasors(amplitude, phase) -> np.ndarray:
    """Complex amplitudes c of a multisine sum_k A sin(w t + phi) = Im(sum_k c_k e^{j w t})."""
    return np.asarray(amplitude, dtype=float) * np.exp(1j * np.asarray(phase, dtype=float))


def synthesise(t: np.ndarray, omega: np.ndarray, phasor: np.ndarray) -> np.ndarray:
    """Steady-state sum of sines Im(sum_k c_k e^{j w_k t}) (Eq. 2 with complex amplitudes)."""
    sin, cos = sine_basis(t, omega)
    return sin @ phasor.real + cos @ phasor.imag


def sine_basis(t: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sin(w t) and cos(w t) as (len(t), len(w)) matrices; cached for the last few grids."""
    t = np.asarray(t, dtype=float)
    omega = np.asarray(omega, dtype=float)
    key = (t.size, float(t[0]) if t.size else 0.0, float(t[-1]) if t.size else 0.0,
           omega.tobytes())
    hit = _BASIS_CACHE.get(key)
    if hit is None or hit[0].shape[0] != t.size:
        arg = np.multiply.outer(t, omega)
        hit = (np.sin(arg), np.cos(arg))
        if len(_BASIS_CACHE) > 16:
            _BASIS_CACHE.clear()
        _BASIS_CACHE[key] = hit
    return hit


_BASIS_CACHE: dict = {}


def filtered_noise(rng, n: int, fs: float, shape, rms: float) -> np.ndarray:
    """Gaussian noise of ``n`` samples with amplitude spectrum ``shape(omega)``, scaled to ``rms``.

    Synthesised in the frequency domain (independent complex Gaussian bins times the filter
    response, inverse real FFT); zero mean.
    """
    k = np.arange(n // 2 + 1)
    w = 2 * np.pi * k * fs / n
    spec = (rng.standard_normal(k.size) + 1j * rng.standard_normal(k.size)) * shape(w)
    spec[0] = 0.0
    x = np.fft.irfft(spec, n)
    sd = x.std()
    return x * (rms / sd) if sd > 0 else x


def quantise(x_mm: np.ndarray, pitch_mm: float) -> np.ndarray:
    """Touch registration on the pixel grid: integer pixel index (the logged mm = index*pitch)."""
    return np.rint(np.asarray(x_mm) / pitch_mm).astype(np.int64)


def drag_latency(speed_mm_s: np.ndarray, app: dict) -> np.ndarray:
    """Drag latency [s] as a function of finger speed (Fig. 9): 80 ms at rest, 70 ms fast."""
    frac = np.clip(np.asarray(speed_mm_s) / app["drag_latency_speed_mm_s"], 0.0, 1.0)
    return app["drag_latency_rest_s"] - (
        app["drag_latency_rest_s"] - app["drag_latency_fast_s"]) * frac


def delay_split(tau: float, app: dict, latency_s: float) -> dict[str, float]:
    """Split of the total BDFT delay tau [s]: motion system + biomechanics + screen.

    tau_motion (command -> cabin) and tau_screen (finger -> registered touch) are apparatus
    values; the biomechanical delay is the remainder tau - tau_motion - tau_screen (negative when
    the lumped second-order model's phase already covers the biomechanical lag, see
    docs/simulator.md).
    """
    motion = app["motion_delay_s"]
    return {"tau_motion": motion, "tau_screen": latency_s, "tau_bio": tau - motion - latency_s}


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile 10 s^3 - 15 s^4 + 6 s^5 for s in [0, 1] (Flash & Hogan 1985)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


STEP_HALF_MM = 148.5 / 2
STEP_ENDPOINTS = ((-STEP_HALF_MM, STEP_HALF_MM), (STEP_HALF_MM, STEP_HALF_MM),
                  (STEP_HALF_MM, -STEP_HALF_MM), (-STEP_HALF_MM, -STEP_HALF_MM))
"""Four endpoints on a square 500 px (148.5 mm) apart, centred on the screen (Fig. 4) [mm]."""


def step_sequence(rng, n_dwell: int) -> np.ndarray:
    """Endpoint index of every dwell: start anywhere, each jump to one of the other three."""
    seq = np.empty(n_dwell, dtype=int)
    seq[0] = rng.integers(4)
    for i in range(1, n_dwell):
        seq[i] = (seq[i - 1] + rng.integers(1, 4)) % 4
    return seq


def step_voluntary(t: np.ndarray, seq: np.ndarray, dwell: float, rng, st: dict,
                   app: dict) -> tuple[np.ndarray, np.ndarray]:
    """Voluntary finger path (y, z) [mm] of the step task, registered with the drag latency.

    Each jump: reaction time, minimum-jerk movement, overshoot o D (t/T) e^{1-t/T} decaying
    after arrival, and a per-dwell aiming offset. The screen registers the finger with a
    speed-dependent latency (Fig. 9), applied by evaluating the path at t - L(v(t)).
    """
    ends = np.array(STEP_ENDPOINTS)[seq]
    n_dwell = len(seq)
    rt = rng.uniform(*st["reaction_time_s"], n_dwell)
    mt = rng.uniform(*st["movement_time_s"], n_dwell)
    over = rng.normal(st["overshoot_fraction"], st["overshoot_sd"], n_dwell)
    scale = np.array([st["axis_scale"]["y"], st["axis_scale"]["z"]])
    aim = rng.normal(0.0, st["aim_sd_mm"], (n_dwell, 2)) * scale
    targets = ends + aim

    def path(tt):
        k = np.clip((tt // dwell).astype(int), 0, n_dwell - 1)
        t0 = k * dwell + rt[k]
        prev = np.where(k[:, None] > 0, targets[np.maximum(k - 1, 0)], targets[0])
        jump = targets[k] - prev
        prog = minimum_jerk((tt - t0) / mt[k])
        after = np.clip(tt - t0 - mt[k], 0.0, None) / st["overshoot_time_s"]
        bump = after * np.exp(1.0 - after)
        return prev + jump * (prog + over[k] * bump)[:, None], t0 + mt[k]

    pos, arrival = path(t)
    speed = np.hypot(*np.gradient(pos, t, axis=0).T)
    registered, _ = path(t - drag_latency(speed, app))
    return registered, arrival


def write_tsv(df: pd.DataFrame, path) -> None:
    """Small tables: the project's TSV convention (:func:`bdft.io.write_tsv`)."""
    io.write_tsv(df, path)


# --------------------------------------------------------------------------------------------
# One participant
# --------------------------------------------------------------------------------------------


def _condition_names(conditions: dict) -> dict[tuple[str, str], str]:
    """(motion axis, screen axis) -> configured condition name."""
    return {(c["motion_axis"], c["input"].split("_")[1]): name for name, c in conditions.items()}


def _channels(axis: str, base: dict[str, dict], opts: dict) -> dict:
    """Feedthrough parameters of both screen axes for a run with motion ``axis``.

    ``base`` holds the run's HOR and VER parameters. Sway -> touch_y: HOR; heave -> touch_z:
    VER; the off-axis input gets the cross-axis gain; surge -> touch_z: VER dynamics with
    ``surge.ver_gain_ratio`` G, surge -> touch_y: HOR dynamics with ``surge.hor_gain_ratio``.
    Returns {screen axis: (params, source condition)}.
    """
    cross = opts["cross_axis_gain"]
    if axis == "y":
        chans = {"y": (dict(base["HOR"]), "HOR"),
                 "z": ({**base["VER"], "G": cross * base["VER"]["G"]}, "VER")}
    elif axis == "z":
        chans = {"z": (dict(base["VER"]), "VER"),
                 "y": ({**base["HOR"], "G": cross * base["HOR"]["G"]}, "HOR")}
    elif axis == "x":
        su = opts["surge"]
        chans = {"z": ({**base["VER"], "G": su["ver_gain_ratio"] * base["VER"]["G"]}, "VER"),
                 "y": ({**base["HOR"], "G": su["hor_gain_ratio"] * base["HOR"]["G"]}, "HOR")}
    else:
        chans = {}
    return chans


def _participant_draws(job: dict) -> dict:
    """One participant's own draws and means, everything the run parameters need.

    The operator (visual delay, crossover, remnant rms), the arm mode, the session-1 means
    (``mean1``) and day-2 means (``mean2``) per condition, the within CVs, the remnant level
    per screen axis and the session-2 gain change; each from its own random stream.
    """
    opts, op_defaults = job["options"], job["options"]["operator"]
    seed, p_index, pid = job["seed"], job["p_index"], job["participant_id"]
    rng_p = _rng(seed, p_index, 3)
    op = dict(op_defaults)
    op["visual_delay_s"] = float(op_defaults["visual_delay_s"]
                                 + rng_p.normal(0, op_defaults["visual_delay_sd_s"]))
    op["crossover_rad_s"] = float(max(op_defaults["crossover_rad_s"]
                                      + rng_p.normal(0, op_defaults["crossover_sd_rad_s"]), 1.0))
    remnant_rms = float(_lognormal(rng_p, op_defaults["remnant_rms_mm"],
                                   op_defaults["remnant_rms_cv"]))
    mode = participant_arm_mode(_rng(seed, p_index, 7), opts["mismatch"])
    runs_s1 = job["session1_parameters"]
    stats = job["stats"].set_index(["condition", "parameter"])
    s2 = opts["session2"]
    mean1 = {c: runs_s1[c][list(PARAMS)].mean().to_dict() for c in ("HOR", "VER")}
    rho = {c: float(s2["shrink_to_population"].get(c, 0.0)) for c in ("HOR", "VER")}
    mean2 = {c: {p: (1.0 - rho[c]) * mean1[c][p] + rho[c] * stats.at[(c, p), "mean"]
                 for p in PARAMS} for c in ("HOR", "VER")}
    cv_w = {c: {p: stats.at[(c, p), "cv_within"] for p in PARAMS} for c in ("HOR", "VER")}
    remnant_level = {a: remnant_axis_level(op, a, mean1[c]["G"], stats.at[(c, "G"), "mean"])
                     for a, c in (("y", "HOR"), ("z", "VER"))}
    rng_g = _rng(seed, p_index, 4)
    change = {c: float(rng_g.normal(s2["gain_change_mean"], s2["gain_change_sd"]))
              for c in ("HOR", "VER")}
    for c, v in (s2["gain_change_override"].get(pid) or {}).items():
        change[c] = float(v)
    return {"op": op, "remnant_rms": remnant_rms, "mode": mode, "mean1": mean1,
            "mean2": mean2, "cv_w": cv_w, "remnant_level": remnant_level, "change": change}


def _run_plans(job: dict, draws: dict) -> list[dict]:
    """The BDFT parameters of every run of one participant, in the design's order.

    Per run: the design row, its random generator (after the parameter draws; the synthesis
    continues it), ``base`` (the HOR and VER parameter sets; both screen axes use them) and
    ``from_b`` (the conditions whose truth is a session-1 Appendix B run).
    """
    s2 = job["options"]["session2"]
    runs_s1 = {c: runs[list(PARAMS)].to_dict("records")
               for c, runs in job["session1_parameters"].items()}
    ses1 = job["sessions"]["identification"]
    used = {c: 0 for c in ("HOR", "VER")}
    plans = []
    for row in job["design"].itertuples(index=False):
        rng_run = _rng(job["seed"], job["p_index"], 5, job["session_index"][row.session],
                       row.run)
        base = {}
        from_b = set()
        main = {"y": "HOR", "z": "VER"}.get(row.axis)
        for c in ("HOR", "VER"):
            if row.session == ses1:
                if c == main and not row.training and used[c] < len(runs_s1[c]):
                    base[c] = dict(runs_s1[c][used[c]])
                    used[c] += 1
                    from_b.add(c)
                else:
                    base[c] = _draw_run(rng_run, draws["mean1"][c], draws["cv_w"][c])
            else:
                scale2 = s2["within_scale"] * s2["within_condition_scale"].get(c, 1.0)
                cv2 = {p: v * scale2 for p, v in draws["cv_w"][c].items()}
                base[c] = _draw_run(rng_run, draws["mean2"][c], cv2, 1.0 + draws["change"][c])
        plans.append({"row": SimpleNamespace(**row._asdict()), "rng": rng_run, "base": base,
                      "from_b": from_b})
    return plans


def _mode_row(mode: dict | None) -> list[float]:
    """An arm mode as the row (gain a, omega_a [rad/s], zeta_a) of :func:`true_responses`."""
    return [0.0, 1.0, 1.0] if not mode or not mode["gain"] else \
        [float(mode["gain"]), float(mode["omega"]), float(mode["zeta"])]


def simulated_disturbance(forcing, measurement_time_s: float, axes) -> pd.DataFrame:
    """The disturbance the simulator moves every motion axis with (bdft.signals): the design's
    disturbance of ``axes``, which must be the same lines on every axis (the simulator's truth
    is solved on one set of lines). Raises :class:`bdft.signals.DesignError` for a design
    whose axes differ."""
    tables = [signals.disturbance_table(forcing, measurement_time_s, a) for a in axes]
    first = tables[0]
    for axis, table in zip(axes, tables, strict=True):
        if not first[["n", "amplitude_m", "phase"]].equals(table[["n", "amplitude_m", "phase"]]):
            raise signals.DesignError(
                f"the forcing design gives motion axis {axis} its own disturbance; the "
                "simulator moves every axis with one disturbance (signal 'disturbance')")
    return first


def _solve_truth(omega, participants: list[tuple[dict, dict, list[dict]]]) -> None:
    """The true dynamics and the truth of every run of the given participants, in two batches.

    ``participants``: (job, draws, plans) as of :func:`_participant_draws` and
    :func:`_run_plans`; ``omega`` the disturbance lines [rad/s]. First the Eq. 4 parts of all
    session-1 Appendix B runs (:func:`eq4_parts_for_projection`, one chord solve for all),
    then the Eq. 5 projections of every other screen channel of every run
    (:func:`eq4_projections`, one batch). Adds to each plan ``channels``: {screen axis:
    (truth, source condition, Eq. 4 part, Eq. 5 cost)} and ``H_true``: {screen axis: true
    dynamics at ``omega``}. A row's result does not depend on the others in its batch.
    """
    solve = []  # (plan, condition) of the Eq. 4 parts to solve for
    for job, draws, plans in participants:
        project_b = bool(job["options"]["mismatch"]["project_to_appendix_b"])
        mode = draws["mode"]
        for plan in plans:
            plan["eq4_part"] = dict(plan["base"])
            if project_b and mode and mode["gain"]:
                solve += [(plan, c, mode) for c in sorted(plan["from_b"])]
    solved = {}
    if solve:
        targets = np.array([[plan["base"][c][p] for p in PARAMS] for plan, c, _ in solve])
        modes = np.array([_mode_row(m) for _, _, m in solve])
        x, proj, cost = eq4_parts_for_projection(omega, targets, modes)
        for i, (plan, c, _) in enumerate(solve):
            plan["eq4_part"][c] = dict(zip(PARAMS, map(float, x[i]), strict=True))
            solved[(id(plan), c)] = (proj[i], cost[i])
    pending, H_rows, starts = [], [], []
    for job, draws, plans in participants:
        mode = draws["mode"]
        for plan in plans:
            plan["channels"], plan["H_true"] = {}, {}
            for a, (prm, src) in _channels(plan["row"].axis, plan["eq4_part"], job["options"]
                                           ).items():
                plan["H_true"][a] = true_response(omega, prm, mode)
                if src in plan["from_b"] and (id(plan), src) in solved and prm == \
                        plan["eq4_part"][src]:
                    proj, cost = solved[(id(plan), src)]
                    plan["channels"][a] = (dict(zip(PARAMS, map(float, proj), strict=True)),
                                           src, prm, float(cost))
                    continue
                start = plan["base"][src] if src in plan["from_b"] else prm
                pending.append((plan, a, src, prm))
                H_rows.append(plan["H_true"][a])
                starts.append([{**start, "G": prm["G"]}[p] for p in PARAMS])
    if pending:
        X, cost = eq4_projections(omega, np.array(H_rows), np.array(starts))
        for i, (plan, a, src, prm) in enumerate(pending):
            plan["channels"][a] = (dict(zip(PARAMS, map(float, X[i]), strict=True)), src, prm,
                                   float(cost[i]))


def simulate_participant(job: dict) -> tuple[list[dict], list[dict]]:
    """Simulate and write every run of one participant; return its truth and true-FRF rows.

    ``job`` may carry the participant's ``draws`` and solved ``plans`` (:func:`simulate_cohort`
    solves the truth of all participants in one batch); otherwise they are made here.
    """
    opts, app, op_defaults, st = job["options"], job["options"]["apparatus"], \
        job["options"]["operator"], job["options"]["step"]
    pid = job["participant_id"]
    fs = float(app["sampling_frequency"])
    n = int(round(app["run_duration_s"] * fs))
    t = np.arange(n) / fs
    tm = job["measurement_time_s"]
    window = [round(app["run_duration_s"] - tm, 6), float(app["run_duration_s"])]
    pitch = app["pixel_pitch_mm"]
    dist = simulated_disturbance(job["forcing"], tm, job["accel_axes"])
    w_d = dist["omega"].to_numpy()
    draws, plans = job.get("draws"), job.get("plans")
    if plans is None:
        draws = _participant_draws(job)
        plans = _run_plans(job, draws)
        _solve_truth(w_d, [(job, draws, plans)])
    op, remnant_rms, mode = draws["op"], draws["remnant_rms"], draws["mode"]
    remnant_level, change = draws["remnant_level"], draws["change"]
    # a(t) = -sum A w^2 sin(w t + phi): complex amplitudes of the acceleration lines
    accel_phasor = -line_phasors(dist["accel_amplitude"], dist["phase"])
    accel_axis = synthesise(t, w_d, accel_phasor)
    tgt = {a: signals.target_table(a, job["forcing"], tm) for a in SCREEN_AXES}
    latency = app["pursuit_latency_s"]
    loop_t = {a: operator_loop(tgt[a]["omega"].to_numpy(), op, latency)["target"]
              for a in SCREEN_AXES}
    w_r = op["remnant_break_rad_s"]

    def remnant_shape(w):
        return np.abs(operator_loop(w, op, latency)["sensitivity"] / (1j * w / w_r + 1))

    drift_w = 1.0 / st["drift_time_s"]

    def drift_shape(w):
        return 1 / np.abs(1j * w + drift_w)

    def tremor_shape(w):
        return ((w > 2 * np.pi * 8) & (w < 2 * np.pi * 12)).astype(float)

    shapes = _ShapeCache(n, fs)
    cond_name = _condition_names(job["conditions"])
    ses1 = job["sessions"]["identification"]
    # log columns that repeat from run to run: their text once (bdft.io records)
    records = _LogRecords()
    # time = i / fs exactly: i/100 has two decimals; other rates are written to 1 us
    time_column = ((np.arange(n, dtype=np.int64), 2) if fs == 100
                   else (np.rint(t * 1e6).astype(np.int64), 6))
    truth_rows, frf_rows = [], []
    beh_root = Path(job["raw_dir"]) / pid
    for plan in plans:
        row, rng_run = plan["row"], plan["rng"]
        chans, H_true = plan["channels"], plan["H_true"]
        registration_shift = {}
        rms_run = remnant_rms * float(_lognormal(_rng(job["seed"], job["p_index"], 8,
                                                      job["session_index"][row.session],
                                                      row.run), 1.0,
                                                 op_defaults["remnant_run_cv"]))
        accel = {a: np.zeros(n) for a in job["accel_axes"]}
        if row.axis != "none":
            accel[row.axis] = accel_axis
        touch = {}
        extra = {}
        target = {}
        if row.task == "pursuit":
            sign = signals.MIRROR_SIGNS[row.realisation % 4]
            for i, a in enumerate(SCREEN_AXES):
                tb = tgt[a]
                ph = sign[i] * line_phasors(tb["amplitude_mm"], tb["phase"])
                target[a] = synthesise(t, tb["omega"].to_numpy(), ph)
                u = synthesise(t, tb["omega"].to_numpy(), loop_t[a] * ph)
                if a in chans:
                    u = u + synthesise(t, w_d, H_true[a] * accel_phasor)
                u = u + filtered_noise(rng_run, n, fs, shapes.get("remnant", remnant_shape),
                                       rms_run * remnant_level[a])
                touch[a] = u
            if op_defaults["pursuit_latency_nonlinear"]:
                # the screen registers the finger at t - L(v(t)); the mean latency is in tau
                d_lat = drag_latency_jitter(touch["y"], touch["z"], fs, app)
                measured = t >= window[0]
                registration_shift = {
                    a: registration_delay_shift(touch["y"][measured], touch["z"][measured],
                                                fs, app, a) for a in chans}
                touch = {a: np.interp(t - d_lat, t, u) for a, u in touch.items()}
        else:
            dwell = job["dwell_s"]
            n_dwell = int(math.ceil(app["run_duration_s"] / dwell))
            seq = step_sequence(rng_run, n_dwell)
            ends = np.array(STEP_ENDPOINTS)[seq]
            k = np.minimum((t // dwell).astype(int), n_dwell - 1)
            target = {"y": ends[k, 0], "z": ends[k, 1]}
            vol, arrival = step_voluntary(t, seq, dwell, rng_run, st, app)
            blend = np.exp(-np.clip(t - arrival, 0.0, None) / st["hold_blend_time_s"])
            for i, a in enumerate(SCREEN_AXES):
                scale = st["axis_scale"][a]
                u = vol[:, i].copy()
                if a in chans:
                    p_run, src = chans[a][0], chans[a][1]
                    H_p = H_true[a]
                    hold = {"G": p_run["G"] * st["hold_gain_ratio"][src],
                            "omega": st["hold_omega_rad_s"], "zeta": st["hold_zeta"],
                            "tau": p_run["tau"]}
                    H_h = models.gain_msd_delay_response(w_d, *(hold[p] for p in PARAMS))
                    b_p = synthesise(t, w_d, H_p * accel_phasor)
                    b_h = synthesise(t, w_d, H_h * accel_phasor)
                    u = u + blend * b_p + (1 - blend) * b_h
                    extra[a] = hold
                u = u + filtered_noise(rng_run, n, fs, shapes.get("drift", drift_shape),
                                       st["drift_sd_mm"] * scale)
                u = u + filtered_noise(rng_run, n, fs, shapes.get("tremor", tremor_shape),
                                       st["tremor_sd_mm"] * scale)
                touch[a] = u
        # --- write the log and sidecar
        stem = (f"{pid}_{row.session}_task-{row.task}_acq-{row.axis}_run-{row.run:02d}_beh")
        cols = {"time": records.get(("time",), *time_column)}
        for a in SCREEN_AXES:
            key = ("target", a, row.task, row.realisation % 4) if row.task == "pursuit" \
                else None
            cols[f"target_{a}"] = records.get(key, np.rint(target[a] * 1e3).astype(np.int64), 3)
        for a in job["accel_axes"]:
            moving = a == row.axis
            cols[f"accel_{a}"] = records.get(("accel", a, moving),
                                             np.rint(accel[a] * 1e6).astype(np.int64), 6)
        pitch_um = int(round(pitch * 1000))
        for i, a in enumerate(SCREEN_AXES):
            half_px = int(app["screen_px"][i] * 0.297 / pitch) // 2
            px = np.clip(quantise(touch[a], pitch), -half_px, half_px)
            cols[f"touch_{a}"] = (px * pitch_um, 3)
        cols["contact"] = records.get(("contact",), np.ones(n, dtype=np.int64), 0, last=True)
        order = ["time", "target_y", "target_z"] + [f"accel_{a}" for a in job["accel_axes"]] \
            + ["touch_y", "touch_z", "contact"]
        sidecar = {
            "SamplingFrequency": int(fs) if float(fs).is_integer() else fs,
            "TaskName": row.task,
            "MotionAxis": None if row.axis == "none" else row.axis,
            "Training": bool(row.training),
            "MeasurementWindow": window,
            "TaskDescription": ("multisine pursuit dragging task (Table 1)" if row.task ==
                                "pursuit" else "step (drag between four endpoints, Fig. 4)"),
        }
        if row.task == "pursuit":
            sidecar["TargetMirror"] = list(signals.MIRROR_SIGNS[row.realisation % 4])
        else:
            sidecar["StepDwell"] = float(job["dwell_s"])
            sidecar["StepEndpoints"] = [list(e) for e in STEP_ENDPOINTS]
        io.write_run_log(beh_root / row.session / "beh", stem, {c: cols[c] for c in order},
                         sidecar, int(opts["gzip_level"]))
        # --- truth rows: one per screen channel of a moving run, one "none" row otherwise
        common = {"participant_id": pid, "session": row.session, "run": row.run,
                  "task": row.task, "axis": row.axis, "training": bool(row.training),
                  "visual_delay_s": op["visual_delay_s"], "crossover_rad_s": op["crossover_rad_s"],
                  "remnant_rms_mm": remnant_rms,
                  "session_gain_change": change.get("HOR") if row.session != ses1 else 0.0}
        if not chans:
            truth_rows.append({**common, "condition": "none", "input": "",
                               **{p: np.nan for p in PARAMS}})
        for a, (prm, src, prm_eq4, cost) in sorted(chans.items()):
            name = cond_name.get((row.axis, a), f"{row.axis.upper()}_TO_{a.upper()}")
            shift = registration_shift.get(a, 0.0)
            H_registered = registered_response(w_d, H_true[a], shift)
            for k, (wk, hk, hr) in enumerate(zip(w_d, H_true[a], H_registered, strict=True),
                                             start=1):
                frf_rows.append({"participant_id": pid, "session": row.session,
                                 "run": row.run, "condition": name, "input": f"touch_{a}",
                                 "k": k, "omega": wk, "H_re": hk.real, "H_im": hk.imag,
                                 "H_registered_re": hr.real, "H_registered_im": hr.imag})
            split = delay_split(prm["tau"], app, latency if row.task == "pursuit"
                                else app["drag_latency_rest_s"])
            r = {**common, "condition": name, "input": f"touch_{a}", **prm, **split,
                 "session_gain_change": change[src] if row.session != ses1 else 0.0,
                 "remnant_rms_run_mm": rms_run,
                 "remnant_rms_input_mm": rms_run * remnant_level.get(a, 0.0),
                 **{f"eq4_part_{p}": prm_eq4[p] for p in PARAMS},
                 "arm_mode_gain": mode["gain"], "arm_mode_omega": mode["omega"],
                 "arm_mode_zeta": mode["zeta"], "projection_eq5_cost": cost,
                 "registration_delay_shift_s": shift}
            if a in extra:
                r.update({f"step_hold_{p}": extra[a][p] for p in PARAMS})
            truth_rows.append(r)
    return truth_rows, frf_rows


class _ShapeCache:
    """Amplitude spectra of :func:`filtered_noise` on one run's FFT grid, computed once per
    name (the remnant, drift and tremor filters of a participant)."""

    def __init__(self, n: int, fs: float):
        self.n, self.fs, self.values = n, fs, {}

    def get(self, name: str, shape):
        if name not in self.values:
            w = 2 * np.pi * np.arange(self.n // 2 + 1) * self.fs / self.n
            spectrum = shape(w)
            self.values[name] = lambda _w, s=spectrum: s
        return self.values[name]


class _LogRecords:
    """The text records (:func:`bdft.io._fixed_point_chars`) of log columns that repeat from
    run to run (time, contact, the acceleration and the pursuit targets), made once per key."""

    def __init__(self):
        self.values = {}

    def get(self, key, q: np.ndarray, decimals: int, last: bool = False):
        if key is None:
            return (q, decimals)
        if key not in self.values:
            self.values[key] = io._fixed_point_chars(q, decimals, "\n" if last else "\t")
        return self.values[key]


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def _sessions(analysis_config: dict) -> dict:
    """The identification and evaluation session labels of the analysis config."""
    return {"identification": "ses-1", "evaluation": "ses-2",
            **(analysis_config.get("sessions") or {})}


def cohort_design(sim_config: dict, analysis_config: dict) -> pd.DataFrame:
    """The realised run order of a simulated cohort (:func:`build_design` with the cohort's
    ``simulate`` block and the analysis config's sessions), each run's log file name beside it
    (column ``file``, relative to the raw directory, spec section 2)."""
    design = build_design(sim_config.get("design", "khoshnewiszadeh2020"),
                          int(sim_config.get("n_participants", 18)), int(sim_config["seed"]),
                          sim_config.get("runs_per_condition"),
                          bool(sim_config.get("evaluation_session", True)),
                          _sessions(analysis_config))
    return design.assign(
        file=[f"{r.participant_id}/{r.session}/beh/{r.participant_id}_{r.session}_task-{r.task}"
              f"_acq-{r.axis}_run-{r.run:02d}_beh.tsv.gz" for r in design.itertuples()])


def raw_files(sim_config: dict, analysis_config: dict) -> list[str]:
    """Every file :func:`simulate_cohort` writes into the raw directory, relative to it:
    ``participants.tsv``, each participant's sessions file, every run's log and sidecar. From
    the design alone (nothing is simulated): the declared outputs of rule simulate_cohort."""
    design = cohort_design(sim_config, analysis_config)
    files = ["participants.tsv"]
    files += [f"{p}/{p}_sessions.tsv" for p in participant_ids(
        int(sim_config.get("n_participants", 18)))]
    for log in design["file"]:
        files += [log, log[: -len(".tsv.gz")] + ".json"]
    return files


def simulate_cohort(sim_config: dict, raw_dir, truth_dir, analysis_config: dict) -> None:
    """Write a simulated cohort (spec section 2) to ``raw_dir`` and its truth to ``truth_dir``.

    ``sim_config``: the cohort's ``simulate`` block (design, seed, n_participants,
    runs_per_condition, evaluation_session, options -> overrides of :data:`DEFAULTS`).
    ``analysis_config``: the config sections ``signals``, ``conditions``, ``sessions``, ``step``.
    Truth: ``run_parameters.tsv`` (one row per run and screen input channel), ``design.tsv``,
    ``participants_truth`` columns in run_parameters, ``simulation.json`` (seed, options).
    """
    raw_dir, truth_dir = Path(raw_dir).resolve(), Path(truth_dir).resolve()
    if truth_dir == raw_dir or raw_dir in truth_dir.parents:
        raise ValueError(f"the truth directory {truth_dir} must not be inside the raw directory")
    opts = resolve_options(sim_config.get("options"))
    design_name = sim_config.get("design", "khoshnewiszadeh2020")
    seed = int(sim_config["seed"])
    n = int(sim_config.get("n_participants", 18))
    rpc = sim_config.get("runs_per_condition")
    evaluation = bool(sim_config.get("evaluation_session", True))
    sig = analysis_config.get("signals", {}) or {}
    sessions = _sessions(analysis_config)
    conditions = analysis_config.get("conditions") or {
        "HOR": {"motion_axis": "y", "input": "touch_y"},
        "VER": {"motion_axis": "z", "input": "touch_z"}}
    step_cfg = analysis_config.get("step") or {}
    tm = float(sig.get("measurement_time_s", signals.MEASUREMENT_TIME_S))
    forcing = signals.forcing_records(sig.get("forcing"))
    if tm > opts["apparatus"]["run_duration_s"]:
        raise ValueError("measurement_time_s is longer than the run")

    design = cohort_design(sim_config, analysis_config)
    people = draw_participants(n, seed, opts)
    table = appendix_b()
    stats = population_statistics(table)
    uses_x = design_name == "mobertz2017" or any(
        c["motion_axis"] == "x" for c in conditions.values())
    accel_axes = ("x", "y", "z") if uses_x else ("y", "z")
    days = opts["days_between_sessions"]
    first = date.fromisoformat(opts["first_session_date"])

    raw_dir.mkdir(parents=True, exist_ok=True)
    truth_dir.mkdir(parents=True, exist_ok=True)
    write_tsv(people, raw_dir / "participants.tsv")
    session_index = {s: i for i, s in enumerate(sorted(design["session"].unique()), start=1)}
    jobs = []
    for p_index, pid in enumerate(participant_ids(n), start=1):
        rng = _rng(seed, p_index, 6)
        d1 = first + timedelta(days=int((p_index - 1) // 2 * 2 + rng.integers(0, 2)))
        dates = [{"session_id": sessions["identification"], "acq_date": d1.isoformat()}]
        if evaluation:
            d2 = d1 + timedelta(days=int(rng.integers(days[0], days[1] + 1)))
            dates.append({"session_id": sessions["evaluation"], "acq_date": d2.isoformat()})
        (raw_dir / pid).mkdir(parents=True, exist_ok=True)
        write_tsv(pd.DataFrame(dates), raw_dir / pid / f"{pid}_sessions.tsv")
        wz = (people.at[p_index - 1, "weight_kg"] - opts["participants"]["weight_mean"]) \
            / opts["participants"]["weight_sd"]
        jobs.append({
            "options": opts, "seed": seed, "p_index": p_index, "participant_id": pid,
            "design": design[design["participant_id"] == pid], "raw_dir": str(raw_dir),
            "session1_parameters": participant_parameters(p_index, seed, opts, wz, stats, table),
            "stats": stats, "sessions": sessions, "session_index": session_index,
            "conditions": conditions, "measurement_time_s": tm, "forcing": forcing,
            "dwell_s": float(step_cfg.get("dwell_s", 3.0)), "accel_axes": accel_axes,
        })
    # the truth of every participant's runs in one batch (rows independent of each other)
    solving = []
    for job in jobs:
        job["draws"] = _participant_draws(job)
        job["plans"] = _run_plans(job, job["draws"])
        solving.append((job, job["draws"], job["plans"]))
    _solve_truth(simulated_disturbance(forcing, tm, accel_axes)["omega"].to_numpy(), solving)
    n_jobs = max(1, int(opts["n_jobs"]))
    if n_jobs > 1 and n > 1:
        with ProcessPoolExecutor(max_workers=min(n_jobs, n)) as pool:
            results = list(pool.map(simulate_participant, jobs))
    else:
        results = [simulate_participant(j) for j in jobs]
    truth = pd.DataFrame([r for rows, _ in results for r in rows])
    true_frf = pd.DataFrame([r for _, rows in results for r in rows])
    lead = ["participant_id", "session", "run", "task", "axis", "condition", *PARAMS]
    truth = truth[lead + [c for c in truth.columns if c not in lead]]
    truth = truth.sort_values(["participant_id", "session", "run", "condition"])
    write_tsv(truth, truth_dir / "run_parameters.tsv")
    if len(true_frf):
        true_frf = true_frf.sort_values(["participant_id", "session", "run", "condition", "k"])
    write_tsv(true_frf, truth_dir / "true_frf.tsv")
    (truth_dir / "README.md").write_text(TRUTH_README)
    write_tsv(design, truth_dir / "design.tsv")
    write_tsv(people, truth_dir / "participants.tsv")
    doc = {
        "seed": seed, "design": design_name, "n_participants": n,
        "runs_per_condition": rpc, "evaluation_session": evaluation,
        "options": {k: v for k, v in opts.items() if k != "n_jobs"},  # n_jobs: no effect
        "sessions": sessions, "conditions": conditions,
        "measurement_time_s": tm, "forcing": forcing,
        "appendix_b_imputation": APPENDIX_B_IMPUTATION,
        "rng": "numpy.random.default_rng([seed, participant_index, stream, ...])",
        "delay_split": "tau = tau_motion + tau_bio + tau_screen (columns of run_parameters.tsv)",
        "truth_definition": TRUTH_DEFINITION,
    }
    (truth_dir / "simulation.json").write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
