"""bdft.runtime: the worker processes and the `snakemake` object of scripts run in them."""

from __future__ import annotations

import pickle

import pytest
from bdft import io, runtime


def test_named_list_gives_entries_by_position_attribute_and_key():
    x = runtime.NamedList(["a.tsv", "b.tsv", "c.tsv"], {"first": "a.tsv", "rest": ["b.tsv", "c.tsv"]})
    assert x[0] == "a.tsv" and x.first == "a.tsv" and x["rest"] == ["b.tsv", "c.tsv"]
    assert list(x) == ["a.tsv", "b.tsv", "c.tsv"] and dict(x.items())["first"] == "a.tsv"
    with pytest.raises(AttributeError):
        _ = x.missing


def test_script_runs_with_the_snakemake_object_it_would_get(tmp_path):
    script = tmp_path / "script.py"
    script.write_text(
        "from bdft.runtime import rule_logging\n"
        "with rule_logging(snakemake) as log:\n"
        "    total = sum(snakemake.params.values) * snakemake.params['scale']\n"
        "    open(snakemake.output.result, 'w').write(f'{snakemake.wildcards.who} {total}')\n"
        "    log.info('wrote %s', snakemake.output[0])\n")
    out, log = tmp_path / "result.txt", tmp_path / "job.log"
    job = {"output": {"items": [str(out)], "named": {"result": str(out)}},
           "params": {"items": [[1, 2, 3], 10], "named": {"values": [1, 2, 3], "scale": 10}},
           "wildcards": {"items": ["sub-01"], "named": {"who": "sub-01"}},
           "log": {"items": [str(log)], "named": {}}, "rule": "demo"}
    runtime.run_script(str(script), job)
    assert out.read_text() == "sub-01 60"
    text = log.read_text()
    assert f"wrote {out}" in text and "peak memory of this process so far" in text


def test_raw_data_errors_survive_the_trip_from_a_worker():
    err = pickle.loads(pickle.dumps(io.RunError("sub-01/x_beh.tsv.gz", "NaN in touch_y")))
    assert isinstance(err, io.RunError)
    assert (err.path, err.problem) == ("sub-01/x_beh.tsv.gz", "NaN in touch_y")
    assert str(err) == "sub-01/x_beh.tsv.gz: NaN in touch_y"


def _fail(path):
    raise io.RunError(path, "time not uniform")


def test_a_job_that_fails_in_a_worker_raises_its_error_here():
    with pytest.raises(io.RunError, match="a_beh.tsv.gz: time not uniform"):
        runtime.run_in_worker(_fail, "a_beh.tsv.gz", max_workers=1)
    # the pool is still usable after a job's exception
    assert runtime.run_in_worker(runtime.peak_rss_mb, max_workers=1) > 0
