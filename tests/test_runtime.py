"""bdft.runtime: the log of a rule's job says where it failed."""

import logging

import pytest
from bdft.runtime import job_logging


def _fail_deep():
    raise KeyError("sub-99")


def test_a_failing_job_logs_its_traceback_and_raises(tmp_path):
    log = tmp_path / "job.log"
    with pytest.raises(KeyError, match="sub-99"), job_logging(str(log), "failing_job") as logger:
        logger.info("started")
        _fail_deep()
    text = log.read_text()
    assert "INFO started" in text
    # the traceback, down to the frame that raised, not only the message
    assert "Traceback (most recent call last)" in text and "_fail_deep" in text
    assert "KeyError: 'sub-99'" in text
    assert not logging.getLogger("failing_job").handlers


def test_a_job_that_succeeds_leaves_its_messages(tmp_path):
    log = tmp_path / "ok.log"
    with job_logging(str(log), "ok_job") as logger:
        logger.warning("excluded run 3")
    assert "WARNING excluded run 3" in log.read_text()
