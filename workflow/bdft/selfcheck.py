"""The self-check's state in words (numpy and pandas only): why a parameter of the recovery
summary (bdft.validation.recovery_summary, validation/recovery_summary.tsv) fails, and the
state of the whole check. validation/recovery.png stamps these words and the report's
headline prints them, so that the two agree; the report imports this module without the
fitting code of bdft.validation."""

from __future__ import annotations

import numpy as np
import pandas as pd


def recovery_failures(row: dict) -> list[str]:
    """Why a parameter row of :func:`recovery_summary` fails, each reason in words with its
    numbers (e.g. "95th pct |error| 12.5 % > 10 %"); empty when it passes. The figure
    (validation/recovery.png) and the report print these same words."""
    def failed(key):
        v = row.get(key, True)
        return not (v is True or str(v).strip().lower() in ("true", "1", "yes"))

    unit = f" {row['unit']}" if row.get("unit") else ""
    out = []
    if failed("pass_p95"):
        out.append(f"95th pct |error| {row['p95_abs_error']:.3g}{unit} > "
                   f"{row['p95_limit']:.3g}{unit}")
    if failed("pass_coverage"):
        side = "above" if row["coverage"] > row["coverage_high"] else "below"
        lo, hi = row.get("coverage_ci_low", np.nan), row.get("coverage_ci_high", np.nan)
        ci = (f" (95 % CI {100 * lo:.1f}-{100 * hi:.1f})"
              if lo is not None and hi is not None and np.isfinite(lo) and np.isfinite(hi)
              else "")
        out.append(f"SE coverage {100 * row['coverage']:.1f} %{ci} {side} "
                   f"{100 * row['coverage_low']:.0f}-{100 * row['coverage_high']:.0f} %")
    if failed("pass_gross"):
        out.append(f"{int(row['n_gross_in_average'])} gross failure(s) in an average")
    if not out and failed("pass"):
        out.append("fails")
    return out


def recovery_state(summary: pd.DataFrame) -> tuple[bool, str]:
    """(passed, the self-check's state in words) of a :func:`recovery_summary` table: "PASS:
    every parameter within its thresholds" or "FAIL: 2 of 4 parameters outside a threshold
    (omega: 95th pct |error| 12.5 % > 10 %; ...)"; the words the figure stamps."""
    rows = [r for r in summary.to_dict("records") if r.get("parameter") != "all"]
    failed = [(r["parameter"], recovery_failures(r)) for r in rows]
    failed = [(p, why) for p, why in failed if why]
    if not failed:
        return True, f"PASS: all {len(rows)} parameters within their thresholds"
    names = {"G": "G", "omega": "ω", "zeta": "ζ", "tau": "τ"}
    return False, (f"FAIL: {len(failed)} of {len(rows)} parameters outside a threshold ("
                   + "; ".join(f"{names.get(p, p)}: {', '.join(why)}" for p, why in failed)
                   + ")")
