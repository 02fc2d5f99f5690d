"""Plausibility diagnostics after identification (issue 12, item 4; stage fit).

A wrong unit or a flipped axis in a lab's logs does not stop the identification; it yields
fits that look like poor BDFT. These checks look at each identified run for the signature of
such an error and name the likely cause:

- ``touch_opposite_target``: the touch moves opposite to the target (correlation of input and
  target over the window below ``flip_target_correlation``): the touch axis is flipped;
- ``frf_phase_lowest_lines``: the FRF's phase at the lowest disturbance lines is near 180 deg
  (|mean phase| above ``flip_phase_deg``), where Eq. 4 has a phase near 0 (the body follows
  the cabin with a positive static gain): the acceleration axis is flipped, or touch and target
  together;
- ``gain_low_frequency``: the FRF's gain at the lowest lines (the static gain G of Eq. 4,
  read from the FRF itself, so it is not limited by the fit's bounds) is more than
  ``gain_factor`` outside the range of the thesis' per-run gains (Appendix B), or the fitted G
  lies at a bound of Table 2 while that gain is more than 1.5x outside the Appendix B range: a
  unit error; the unit slip whose factor brings the gain nearest
  the Appendix B median is named;
- ``delay``: the fitted delay is above ``max_tau_s`` or at its lower bound 0 (a negative
  delay cannot be fitted): a clock offset between the touch and acceleration streams.

A run with a flipped axis gets only the flip checks: its fitted gain and delay follow from the
flip (a fit of an inverted FRF runs into the bounds) and would point to the wrong cause. The
thesis values (resources/paper/) are used only to compare against. :func:`diagnosed`
turns the run table into the participants whose condition is diagnosed (half or more of its
runs), which the OSFA average may leave out (``models.osfa_exclude_diagnosed``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

G0 = 9.80665
DIAGNOSTIC_COLUMNS = ("participant_id", "session", "run", "condition", "check", "value",
                      "likely_cause")
DIAGNOSED_COLUMNS = ("participant_id", "condition", "n_runs", "n_runs_diagnosed", "checks",
                     "likely_cause")
DEFAULTS = {"flip_phase_deg": 135.0, "flip_target_correlation": -0.5, "gain_factor": 3.0,
            "max_tau_s": 0.3, "lowest_lines": 2, "pixel_pitch_mm": 0.297}


def unit_slips(pitch_mm: float = 0.297) -> list[tuple[float, str]]:
    """(factor that corrects the observed gain, the unit slip it undoes). The FRF is touch over
    acceleration [mm/(m/s^2)]: a touch logged in px but read as mm makes it 1/pitch too large,
    an acceleration logged in g but read as m/s^2 makes it g0 too large, and so on."""
    return [
        (1.0 / G0, "acceleration logged in g but read as m/s^2 (set its unit to g)"),
        (G0, "acceleration logged in m/s^2 but read as g (set its unit to m/s^2)"),
        (pitch_mm, f"touch logged in px but read as mm (set its unit to px, pitch {pitch_mm:g} mm)"),
        (1.0 / pitch_mm, "touch logged in mm but read as px (set its unit to mm)"),
        (1e-3, "touch logged in mm but read as m (set its unit to mm)"),
        (1e3, "touch logged in m but read as mm (set its unit to m)"),
    ]


def low_frequency_response(lines: pd.DataFrame, n_lines: int) -> tuple[float, float]:
    """(median gain [mm/(m/s^2)], mean phase [deg]) of the FRF at the ``n_lines`` lowest
    disturbance lines; the phase is the angle of the mean unit phasor (wraps at +-180)."""
    lowest = np.argsort(lines["omega"].to_numpy(), kind="stable")[:n_lines]
    H = lines["H_re"].to_numpy()[lowest] + 1j * lines["H_im"].to_numpy()[lowest]
    gain = float(np.median(np.abs(H)))
    phase = float(np.degrees(np.angle(np.mean(H / np.abs(H)))))
    return gain, phase


def gain_reference(appendix_b: pd.DataFrame, condition: str) -> tuple[float, float, float]:
    """(min, median, max) of the thesis' per-run gains G of a condition (Appendix B)."""
    column = f"G_{condition}"
    values = pd.to_numeric(appendix_b[column], errors="coerce").dropna().to_numpy() \
        if column in appendix_b else np.array([])
    if values.size == 0:  # a condition the thesis does not have: both conditions together
        values = pd.to_numeric(appendix_b.filter(like="G_").stack(), errors="coerce").dropna()
        values = np.asarray(values, dtype=float)
    return float(values.min()), float(np.median(values)), float(values.max())


def unit_cause(gain: float, reference: tuple[float, float, float], pitch_mm: float) -> str:
    """The unit slip whose correction brings ``gain`` nearest the reference median (on a log
    scale), if the corrected gain then lies within the reference range widened by 1.5x."""
    low, median, high = reference
    best = None
    for factor, slip in unit_slips(pitch_mm):
        corrected = gain * factor
        distance = abs(np.log(corrected / median))
        if low / 1.5 <= corrected <= high * 1.5 and (best is None or distance < best[0]):
            best = (distance, slip, corrected)
    if best is None:
        return (f"unit error: gain {gain:.3g} mm/(m/s^2) is far outside {low:.3g}-{high:.3g} "
                f"(Appendix B) and no single unit slip explains it")
    return f"unit error: {best[1]}; corrected gain {best[2]:.3g} mm/(m/s^2)"


#: What :func:`run_diagnostics` reads of a run's fits row (besides the run's keys): the delay,
#: the bound flags, and the signal columns it names in its causes.
RUN_FIELDS = ("tau", "at_bound_G", "at_bound_tau", "input", "target", "acceleration")


def run_diagnostics(run: dict, lines: pd.DataFrame, correlation: float | None,
                    reference: tuple[float, float, float], settings: dict) -> list[dict]:
    """The fired checks of one identified run (``run``: its fits row with the run's keys and
    :data:`RUN_FIELDS`; ``lines``: its FRF lines; ``correlation``: of input and target)."""
    s = {**DEFAULTS, **settings}
    ids = {k: run[k] for k in ("participant_id", "session", "run", "condition")}
    out = []
    gain, phase = low_frequency_response(lines, int(s["lowest_lines"]))
    flipped_touch = correlation is not None and correlation < s["flip_target_correlation"]
    if flipped_touch:
        out.append({**ids, "check": "touch_opposite_target", "value": correlation,
                    "likely_cause": f"flipped touch axis: {run.get('input', 'the input')} moves "
                                    f"opposite to {run.get('target', 'the target')} (check the "
                                    f"format's y_direction/z_direction or the column's sign)"})
    if abs(phase) > s["flip_phase_deg"]:
        cause = ("flipped touch axis (the touch also moves opposite to the target)" if
                 flipped_touch else
                 f"flipped acceleration axis (or touch and target flipped together): the FRF "
                 f"phase at the lowest lines is {phase:.0f} deg where Eq. 4 is near 0 (check the "
                 f"sign of {run.get('acceleration', 'the acceleration column')})")
        out.append({**ids, "check": "frf_phase_lowest_lines", "value": phase,
                    "likely_cause": cause})
    if out:  # a flipped axis: a bad gain or delay fit follows from it and is not reported
        return out
    low, _, high = reference
    factor = float(s["gain_factor"])
    # G at a bound of Table 2 counts when the FRF's own gain is also more than 1.5x outside
    # Appendix B (the thesis' largest per-run G is 35, the upper bound itself, and a cohort's
    # strongest participant may exceed it a little; the unit slips are factors of 3.4 or more)
    at_bound = bool(run.get("at_bound_G", False)) and not low / 1.5 <= gain <= high * 1.5
    if gain > high * factor or gain < low / factor or at_bound:
        why = (f"{gain / high:.3g}x the largest" if gain > high
               else f"{gain / low:.3g}x the smallest")
        bound = ", fitted G at a bound of Table 2" if run.get("at_bound_G", False) else ""
        out.append({**ids, "check": "gain_low_frequency", "value": gain,
                    "likely_cause": f"{unit_cause(gain, reference, s['pixel_pitch_mm'])} "
                                    f"(low-frequency gain {why} of Appendix B{bound})"})
    tau = float(run["tau"])
    if tau > s["max_tau_s"] or (bool(run.get("at_bound_tau", False)) and tau < 1e-3):
        side = (f"above {1000 * s['max_tau_s']:.0f} ms" if tau > s["max_tau_s"]
                else "at the lower bound 0 (the data ask for a negative delay)")
        out.append({**ids, "check": "delay", "value": tau,
                    "likely_cause": f"clock offset between the touch and acceleration streams: "
                                    f"tau = {1000 * tau:.0f} ms is {side}"})
    return out


def input_target_correlation(u: np.ndarray, target: np.ndarray) -> float | None:
    """Pearson correlation of the input and the target over the window (None: no target motion)."""
    u, target = np.asarray(u, dtype=float), np.asarray(target, dtype=float)
    if np.std(target) == 0 or np.std(u) == 0:
        return None
    return float(np.corrcoef(u, target)[0, 1])


def with_input_target_correlation(fits: pd.DataFrame, windows) -> pd.DataFrame:
    """``fits`` with ``input_target_correlation``: of each run's input and target over its
    measurement window (``windows``: the identification windows, bdft.identification.window_key). What
    rule identify_batch keeps for :func:`plausibility_diagnostics`, which reads no log."""
    from bdft.identification import window_key

    values = [input_target_correlation(windows[window_key(run, "input")],
                                       windows[window_key(run, "target")])
              for run in fits[["session", "run", "condition"]].to_dict("records")]
    return fits.assign(input_target_correlation=[np.nan if v is None else v for v in values])


def plausibility_diagnostics(fits: pd.DataFrame, frf: pd.DataFrame, correlations: dict,
                             appendix_b: pd.DataFrame, settings: dict | None = None,
                             conditions: dict | None = None) -> pd.DataFrame:
    """identification/diagnostics.tsv: one row per fired check of every identified run.

    ``fits``: per-run fits with the spec parameters G and tau (and at_bound_G, at_bound_tau);
    ``frf``: the FRF lines of the same runs; ``correlations``: {(participant_id, session, run,
    condition): correlation of input and target} (None: from the fits' column
    ``input_target_correlation``, :func:`with_input_target_correlation`); ``appendix_b``: the
    thesis' per-run values;
    ``conditions``: the config's conditions (their input, target and acceleration columns are
    named in the causes).
    """
    keys = ["participant_id", "session", "run", "condition"]
    if correlations is None:
        column = fits.get("input_target_correlation", pd.Series(np.nan, index=fits.index))
        correlations = {tuple(r): (None if pd.isna(c) else float(c))
                        for r, c in zip(fits[keys].itertuples(index=False, name=None), column,
                                        strict=True)}
    rows = []
    groups = dict(iter(frf.groupby(keys, sort=False))) if len(frf) else {}
    references: dict[str, tuple[float, float, float]] = {}
    # the columns run_diagnostics reads: a whole fits row costs more to build than the checks
    fields = [*keys, *(c for c in RUN_FIELDS if c in fits.columns)]
    for run in fits.sort_values(keys)[fields].to_dict("records"):
        key = tuple(run[k] for k in keys)
        lines = groups.get(key)
        if lines is None:
            continue
        if run["condition"] not in references:
            references[run["condition"]] = gain_reference(appendix_b, run["condition"])
        reference = references[run["condition"]]
        spec = (conditions or {}).get(run["condition"], {})
        run = {**{c: spec[c] for c in ("input", "target", "acceleration") if c in spec}, **run}
        rows += run_diagnostics(run, lines, correlations.get(key), reference, settings or {})
    return pd.DataFrame(rows, columns=list(DIAGNOSTIC_COLUMNS))


def diagnosed(diagnostics: pd.DataFrame, fits: pd.DataFrame) -> pd.DataFrame:
    """Participants and conditions with a diagnostic in half or more of their runs (a unit or
    axis error affects every run of a logger; one odd run is not a diagnosis)."""
    keys = ["participant_id", "condition"]
    n_runs = fits.groupby(keys).size().rename("n_runs")
    if diagnostics.empty:
        return pd.DataFrame(columns=list(DIAGNOSED_COLUMNS))
    per_run = diagnostics.groupby([*keys, "session", "run"])
    flagged = per_run.size().reset_index().groupby(keys).size().rename("n_runs_diagnosed")
    table = pd.concat([n_runs, flagged], axis=1).dropna().reset_index()
    table["n_runs_diagnosed"] = table["n_runs_diagnosed"].astype(int)
    table = table[table["n_runs_diagnosed"] * 2 >= table["n_runs"]].copy()
    checks = diagnostics.groupby(keys)["check"].agg(lambda c: ",".join(sorted(set(c))))
    causes = diagnostics.groupby(keys)["likely_cause"].agg(lambda c: c.value_counts().index[0])
    table["checks"] = [checks[tuple(r)] for r in table[keys].to_numpy()]
    table["likely_cause"] = [causes[tuple(r)] for r in table[keys].to_numpy()]
    return table[list(DIAGNOSED_COLUMNS)].sort_values(keys).reset_index(drop=True)


def causes(diagnostics: pd.DataFrame) -> dict[tuple[str, str], list[str]]:
    """{(participant_id, condition): its likely causes}: one per fired check, the check's most
    frequent cause, the check that fired on the most runs first (ties: by name). What
    ``bdft identify`` writes into the model document of a diagnosed condition."""
    out: dict[tuple[str, str], list[str]] = {}
    if diagnostics.empty:
        return out
    for (pid, condition), rows in diagnostics.groupby(["participant_id", "condition"], sort=True):
        per_check = []
        for check, fired in rows.groupby("check", sort=True):
            n_runs = len(fired[["session", "run"]].drop_duplicates())
            per_check.append((-n_runs, check, fired["likely_cause"].value_counts().index[0]))
        out[(pid, condition)] = [cause for _, _, cause in sorted(per_check)]
    return out
