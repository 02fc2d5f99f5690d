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


def test_a_folder_written_whole_holds_only_its_declared_outputs(tmp_path):
    """bdft.runtime.clear_folder empties a folder a job writes whole (a file of an earlier
    design is not left behind); check_declared names a written file that is not declared."""
    from bdft.runtime import check_declared, clear_folder, place_file

    folder = tmp_path / "raw"
    (folder / "sub-01").mkdir(parents=True)
    (folder / "sub-01" / "old_run-03.tsv.gz").write_text("an earlier design")
    clear_folder(folder)
    assert not folder.exists()
    clear_folder(folder)  # nothing there: nothing to do
    (folder / "sub-01").mkdir(parents=True)
    declared = [folder / "participants.tsv", folder / "sub-01" / "sub-01_sessions.tsv"]
    for path in declared:
        path.write_text("x")
    check_declared(folder, [str(p) for p in declared])
    (folder / "sub-01" / "extra.json").write_text("{}")
    with pytest.raises(ValueError, match=r"1 file\(s\) written that the rule does not declare"):
        check_declared(folder, [str(p) for p in declared])
    # a placed copy has the source's bytes; placing again replaces it
    target = tmp_path / "report" / "figures" / "a.png"
    place_file(declared[0], target)
    place_file(declared[0], target)
    assert target.read_text() == "x"
