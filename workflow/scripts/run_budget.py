"""Rule run_budget: Eq. 6 of SA(n), PP(n), OSFA(n) against the identification runs n (issue 15)."""

import pandas as pd
from bdft import budget, cancel, models, power, signals
from bdft.figures.common import save_figure
from bdft.runtime import participant_files, rule_logging


def read_all(paths):
    tables = [pd.read_csv(p, sep="\t", dtype={"participant_id": str, "session": str}) for p in paths]
    tables = [t for t in tables if len(t)]
    return pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()


with rule_logging(snakemake) as log:
    p = snakemake.params
    fits = budget.fits_from_run_parameters(read_all([snakemake.input.run_parameters]),
                                           p.structure)
    if fits.empty:
        raise ValueError(f"{snakemake.input.run_parameters}: no identification run, no run budget")
    # the run selection of the SA and OSFA averages (column in_average), when the table has one
    included = (fits["in_average"].astype(str).str.lower() == "true").to_numpy() \
        if "in_average" in fits else None
    usable = models.pp_usable_runs(fits, p.structure, p.bounds["lower"], p.bounds["upper"],
                                   p.bound_tolerance)
    if p.evaluation == "session":
        features = cancel.read_cohort_features(
            participant_files(snakemake.input.features, "evaluation"))
        line_n = signals.condition_bins(p.signals["forcing"], p.conditions, "disturbance")
        lines = pd.concat([power._lines_from_features(features[pid], p.conditions, line_n,
                                                      p.signals["measurement_time_s"])
                           for pid in features], ignore_index=True)
    else:
        lines = read_all(participant_files(snakemake.input.frf, "frf"))
    log.info("%d fits, %d line rows, evaluation %s", len(fits), len(lines), p.evaluation)
    cfg = p.run_budget
    table = budget.run_budget(fits, lines, p.structure, list(p.conditions), p.evaluation,
                              max_draws=cfg["max_draws"], seed=cfg["seed"], included=included,
                              usable=usable, log=log,
                              leave_one_out=p.centres == "leave_one_participant_out",
                              components=pd.read_csv(snakemake.input.pp_components, sep="\t"),
                              n_bootstrap=cfg["n_bootstrap"], confidence=cfg["confidence"])
    summary = budget.budget_summary(table, cfg["tolerance_pp"])
    table.to_csv(snakemake.output.budget, sep="\t", index=False, float_format="%.10g")
    summary.to_csv(snakemake.output.summary, sep="\t", index=False, float_format="%.10g")
    for row in summary.itertuples():
        log.info("%s %s: all %d runs %.2f %%, within %g pp from n = %d", row.condition, row.model,
                 row.n_runs_all, row.reduction_all_pct, row.tolerance_pp,
                 row.n_runs_within_tolerance)
    save_figure(budget.budget_figure(table, summary), snakemake.output.figure, dpi=120,
                settings=p.figures)
