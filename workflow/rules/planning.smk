# Stage: planning (power analysis on simulated designs). See docs/ARCHITECTURE.md and
# docs/planning.md. Not part of `rule all`: a planning target, built on request:
#   snakemake results/planning/khoshnewiszadeh2020/power.tsv --cores 2 --configfile config/power.yaml
# The output directory results/planning/<name>/ is config power.name (default: the design, with
# "_split" appended for the cross-validated variant); other names match no rule.
import re

# The power block of the config (schema defaults filled in) with its name resolved.
POWER = {"design": "khoshnewiszadeh2020", "evaluation": "session", **(config.get("power") or {})}
POWER["name"] = POWER.get("name") or (
    POWER["design"] + ("_split" if POWER["evaluation"] == "split" else "")
)
POWER_NAME = re.escape(POWER["name"])


# One pool of simulated participants (bdft.simulate, parameter source population, the design of
# power.design; with an evaluation session unless power.evaluation is split). The truth is
# written beside the pool but nothing of the planning stage reads it.
rule simulate_power_pool:
    output:
        # one archive of the pool's raw logs (spec section 2 layout inside): a planning
        # intermediate that only analyse_power_pool reads, written and replaced as a whole;
        # declared one by one (10,201 files of the default pool) they would cost every
        # snakemake command 0.5 CPU-s
        raw="results/planning/{name}/pool/raw.tar",
        truth=multiext(
            "results/planning/{name}/pool/truth/",
            "run_parameters.tsv",
            "design.tsv",
            "true_frf.tsv",
            "README.md",
            "participants.tsv",
            "simulation.json",
        ),
    log:
        "results/planning/{name}/logs/simulate_power_pool.log",
    benchmark:
        "results/planning/{name}/benchmarks/simulate_power_pool.tsv"
    wildcard_constraints:
        name=POWER_NAME,
    conda:
        "../envs/bdft.yaml"
    threads: 2
    resources:
        mem_mb=1500,
        runtime=30,
    params:
        power=POWER,
        truth_dir=lambda wc: f"results/planning/{wc.name}/pool/truth",
        analysis=simulation_settings(),
        code=code_digest("../scripts/simulate_power_pool.py"),
    script:
        "../scripts/simulate_power_pool.py"


# Every pool participant analysed once with the package, as the pipeline would: validation,
# identification (Eq. 3 FRF, Eq. 5 fit) and SA parameters; the evaluation runs' line spectra
# U, A at the disturbance lines (evaluation session, or the later identification runs of each
# condition with power.evaluation split).
rule analyse_power_pool:
    input:
        raw="results/planning/{name}/pool/raw.tar",
    output:
        sa="results/planning/{name}/pool/sa.tsv",
        lines="results/planning/{name}/pool/lines.tsv",
        fits="results/planning/{name}/pool/fits.tsv",
    log:
        "results/planning/{name}/logs/analyse_power_pool.log",
    benchmark:
        "results/planning/{name}/benchmarks/analyse_power_pool.tsv"
    wildcard_constraints:
        name=POWER_NAME,
    conda:
        "../envs/bdft.yaml"
    threads: 2
    resources:
        mem_mb=2000,
        runtime=60,
    params:
        power=POWER,
        analysis=participant_analysis_settings(),
        code=code_digest("../scripts/analyse_power_pool.py"),
    script:
        "../scripts/analyse_power_pool.py"


# H2 power: for each N of power.n_participants, power.n_cohorts cohorts of N pool members; per
# cohort its own OSFA, Eq. 6 for SA and OSFA, the one-sided paired Wilcoxon of bdft.stats at
# stats.alpha per condition; power = fraction detected, with a binomial CI. power_runs (issue
# 15): the same cohorts with every member's models rebuilt from n of their identification runs
# (power.n_runs; default 1 ... the runs per condition), the power of each of power.models
# (SA, PP) beating the cohort's OSFA(n).
rule power_analysis:
    input:
        sa="results/planning/{name}/pool/sa.tsv",
        lines="results/planning/{name}/pool/lines.tsv",
        fits="results/planning/{name}/pool/fits.tsv",
    output:
        power="results/planning/{name}/power.tsv",
        power_runs="results/planning/{name}/power_runs.tsv",
        runs_figure=report(
            "results/planning/{name}/power_runs.png",
            caption="../../report/planning_power_runs.rst",
            category="Planning",
            subcategory="{name}",
            labels={
                "figure": "SA/PP vs OSFA power by participants and runs",
                "design": "{name}",
            },
        ),
        pool_summary="results/planning/{name}/pool_summary.tsv",
        figure=report(
            "results/planning/{name}/power.png",
            caption="../../report/planning_power.rst",
            category="Planning",
            subcategory="{name}",
            labels={"figure": "H2 power vs participants", "design": "{name}"},
        ),
    log:
        "results/planning/{name}/logs/power_analysis.log",
    benchmark:
        "results/planning/{name}/benchmarks/power_analysis.tsv"
    wildcard_constraints:
        name=POWER_NAME,
    conda:
        "../envs/bdft.yaml"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=30,
    params:
        power=POWER,
        conditions=list(config["conditions"]),
        structure=config["model"]["structure"],
        alpha=config["stats"]["alpha"],
        h2_margin_pp=config["hypotheses"]["h2_margin_pp"],
        bounds=config["model"]["structures"][config["model"]["structure"]],
        bound_tolerance=config["fit"]["bound_tolerance"],
        code=code_digest("../scripts/power_analysis.py"),
    script:
        "../scripts/power_analysis.py"
