"""Many Snakemake dry runs in one process (Snakemake's Python API), for the settings matrix.

A dry run on the command line pays Snakemake's start and imports (about 2 s of its 3) every
time; here they are paid once. Every run builds the workflow and its DAG anew from its own
config file, exactly as ``snakemake --dry-run --configfile FILE --rerun-triggers ...`` does,
and yields the jobs it would run with their reasons.

    python dry_runs.py SPEC.json RESULT.json

SPEC is a list of ``{"workdir", "configfile", "rerun_triggers": [...]}``; RESULT the list of
``{"jobs": [{"rule", "reason", "wildcards", "output"}], "error": null | message}``. With
``"params_changes": true`` the result also has ``"params_changes": [{"rule", "change"}]``, every
job of the DAG whose recorded params differ from the workflow's, also those scheduled for
another reason (an updated input), whose dry-run reason does not say it (``snakemake
--list-changes params`` of Snakemake 9.27 lists every output that has metadata instead).
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

SNAKEFILE = Path(__file__).resolve().parents[1] / "Snakefile"


def cache_snakefile_parsing() -> None:
    """Translate each Snakefile to Python once per process, not once per dry run.

    Snakemake's parser (``snakemake.parser.parse``) turns a Snakefile into Python source; its
    result depends only on the file's text and the rule count it starts from, and it fills the
    file's line map. A dry run spends about a third of its time there. The cached result is
    keyed by both and replays the line map, so each dry run still builds its workflow and DAG
    anew from its own config.
    """
    import snakemake.api  # noqa: F401 (imports snakemake.workflow in its order)
    import snakemake.workflow

    parse = snakemake.workflow.parse
    if getattr(parse, "cached", False):  # once per process
        return
    cache: dict = {}

    def cached_parse(snakefile, workflow, rulecount=0, linemap=None, **kwargs):
        path = snakefile.get_path_or_uri(secret_free=True)
        key = (path, Path(path).read_bytes() if Path(path).is_file() else None, rulecount,
               bool(kwargs))
        if key[1] is None or key not in cache:
            filled: dict = {}
            code, count = parse(snakefile, workflow, rulecount=rulecount, linemap=filled,
                                **kwargs)
            if key[1] is None:
                linemap.update(filled)
                return code, count
            cache[key] = (code, count, filled)
        code, count, filled = cache[key]
        linemap.update(filled)
        return code, count

    cached_parse.cached = True
    snakemake.workflow.parse = cached_parse


class _JobInfo(logging.Handler):
    """Collects the job records that Snakemake's dry run logs."""

    def __init__(self):
        super().__init__()
        self.jobs: list[dict] = []

    def emit(self, record):
        from snakemake_interface_logger_plugins.common import LogEvent

        if getattr(record, "event", None) == LogEvent.JOB_INFO:
            self.jobs.append({"rule": record.rule_name, "reason": str(record.reason),
                              "wildcards": dict(record.wildcards or {}),
                              "output": list(record.output or [])})


def dry_run(workdir: str, configfile: str, rerun_triggers: list[str],
            params_changes: bool = False) -> dict:
    from snakemake.api import (
        ConfigSettings,
        DAGSettings,
        OutputSettings,
        ResourceSettings,
        SnakemakeApi,
        StorageSettings,
    )
    from snakemake.logging import logger
    from snakemake.settings.enums import RerunTrigger

    handler = _JobInfo()
    try:
        with SnakemakeApi(OutputSettings(dryrun=True, quiet=None)) as api:
            logger.addHandler(handler)
            workflow = api.workflow(
                resource_settings=ResourceSettings(cores=1),
                config_settings=ConfigSettings(configfiles=[Path(configfile)]),
                storage_settings=StorageSettings(), snakefile=SNAKEFILE,
                workdir=Path(workdir))
            triggers = frozenset(RerunTrigger[t.upper()] for t in rerun_triggers)
            dag = workflow.dag(DAGSettings(rerun_triggers=triggers))
            dag.execute_workflow(executor="dryrun")
            result = {"jobs": handler.jobs, "error": None}
            if params_changes:
                built = dag.workflow_api._workflow  # the DAG the dry run built
                result["params_changes"] = [
                    {"rule": job.rule.name, "change": str(change)}
                    for job in built.dag.jobs
                    if (change := built.persistence.params_changed(job))]
        return result
    except Exception as error:  # one bad config must not hide the others' results
        return {"jobs": handler.jobs, "error": f"{type(error).__name__}: {error}"}
    finally:
        logger.removeHandler(handler)


def main(spec_path: str, result_path: str) -> None:
    spec = json.loads(Path(spec_path).read_text())
    cache_snakefile_parsing()
    results = [dry_run(s["workdir"], s["configfile"], s.get("rerun_triggers", []),
                       s.get("params_changes", False)) for s in spec]
    Path(result_path).write_text(json.dumps(results))


if __name__ == "__main__":
    main(*sys.argv[1:3])
