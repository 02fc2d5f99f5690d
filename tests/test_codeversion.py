"""The code digest of a rule's job (bdft.codeversion): its script and the bdft modules it
imports, from their code without comments, docstrings or formatting.

Unit tests on small temporary packages, then the project's own scripts; the workflow-level
effect (an edit of bdft/fit.py reruns the jobs that import it) is in test_execution.py.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from bdft import codeversion
from conftest import REPO

SCRIPTS = REPO / "workflow" / "scripts"


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture()
def package(tmp_path, monkeypatch):
    """A package ``bdft`` of four modules in a temporary directory and a script that imports
    one of them: script -> bdft.a -> (inside a function) bdft.sub.b -> (relative) bdft.sub.c;
    bdft.d is imported by nobody. Each test gets a fresh on-disk cache."""
    monkeypatch.setenv("BDFT_CODE_CACHE", str(tmp_path / "cache"))
    root = tmp_path / "pkg" / "bdft"
    write(root / "__init__.py", '"""The package."""\n')
    write(root / "a.py", '''\
        """Module a."""
        import math


        def f(x):
            """Twice x, through b."""
            from bdft.sub import b  # imported where it is used

            return 2 * b.g(x) + math.pi
        ''')
    write(root / "sub" / "__init__.py", "")
    write(root / "sub" / "b.py", '''\
        from .c import h


        def g(x):
            return h(x) + 1
        ''')
    write(root / "sub" / "c.py", '''\
        def h(x):
            return x * 3
        ''')
    write(root / "d.py", "VALUE = 1\n")
    script = write(tmp_path / "scripts" / "job.py", '''\
        """A job."""
        from bdft.a import f

        print(f(1))
        ''')
    return root, script


def digest(package):
    root, script = package
    codeversion.file_summary.cache_clear()
    codeversion._module_imports.cache_clear()
    codeversion._script_modules.cache_clear()
    codeversion.code_digest.cache_clear()
    codeversion._data_digest.cache_clear()
    return codeversion.code_digest(str(script), package_dir=str(root))


def modules(package):
    root, script = package
    codeversion._script_modules.cache_clear()
    return codeversion.imported_modules(str(script), package_dir=str(root))


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_the_transitive_imports_are_followed(package):
    """Through a from-import, an import inside a function and a relative import; the packages
    that the imports run (bdft, bdft.sub) count, a module imported by nobody does not."""
    assert modules(package) == ("bdft", "bdft.a", "bdft.sub", "bdft.sub.b", "bdft.sub.c")


def test_import_forms(tmp_path, monkeypatch):
    monkeypatch.setenv("BDFT_CODE_CACHE", "off")
    root = tmp_path / "bdft"
    for name in ("__init__", "x", "y", "z", "w"):
        write(root / f"{name}.py", "")
    write(root / "rep" / "__init__.py", '''\
        import importlib


        def __getattr__(name):
            return importlib.import_module(f"{__name__}.{name}")
        ''')
    write(root / "rep" / "one.py", "")
    write(root / "rep" / "deep" / "__init__.py", "")
    write(root / "rep" / "deep" / "two.py", "")
    script = write(tmp_path / "s.py", '''\
        import bdft.x
        import numpy
        from bdft import y, z as zed, NOT_A_MODULE
        from os import path
        from bdft.w import anything


        def later():
            from bdft import rep
        ''')
    found = codeversion.imported_modules(str(script), package_dir=str(root))
    # a package that imports its submodules by name at run time counts with all of them
    assert found == ("bdft", "bdft.rep", "bdft.rep.deep", "bdft.rep.deep.two", "bdft.rep.one",
                     "bdft.w", "bdft.x", "bdft.y", "bdft.z")


def test_a_comment_docstring_or_formatting_edit_keeps_the_digest(package):
    root, script = package
    before = digest(package)
    assert before.startswith("code ") and before.endswith(": job.py and 5 bdft modules")
    edit(root / "sub" / "c.py", "    return x * 3\n", "    # a comment\n    return (x\n"
         "            * 3)  # tripled\n")
    edit(root / "a.py", '"""Twice x, through b."""', '"""Another docstring, longer."""')
    edit(root / "a.py", '"""Module a."""', '"""Module a, edited.\n\nMore text.\n"""')
    edit(script, '"""A job."""', "# no docstring any more")
    write(root / "d.py", "VALUE = 2\n")  # imported by nobody
    assert digest(package) == before


@pytest.mark.parametrize(("module", "old", "new"), [
    ("sub/c.py", "x * 3", "x * 4"),           # a transitive import's code
    ("a.py", "2 * b.g(x)", "3 * b.g(x)"),     # a direct import's code
    ("a.py", "import math\n", "import math\nimport bdft.d\n"),  # one more module
    ("sub/__init__.py", "", "LIMIT = 5\n"),   # a package's __init__
    ("../../scripts/job.py", "print(f(1))", "print(f(2))"),  # the script's own code
    ("sub/c.py", "def h(x):", "def h(x, y=0):"),
])
def test_a_code_edit_changes_the_digest(package, module, old, new):
    root, _ = package
    before = digest(package)
    edit((root / module).resolve(), old, new)
    assert digest(package) != before


def test_the_report_templates_count_for_the_jobs_that_render_them(tmp_path, monkeypatch):
    """A module of PACKAGE_DATA (bdft.report.blocks loads the Jinja2 templates) brings the
    files of its folder: a template edit changes the digest of a script that imports it."""
    monkeypatch.setenv("BDFT_CODE_CACHE", "off")
    root = tmp_path / "bdft"
    write(root / "__init__.py", "")
    write(root / "report" / "__init__.py", "")
    write(root / "report" / "blocks.py", "")
    template = write(root / "templates" / "page.html.j2", "<p>{{ x }}</p>\n")
    renders = write(tmp_path / "render.py", "from bdft.report import blocks\n")
    other = write(tmp_path / "other.py", "import bdft\n")
    before = {s: digest((root, s)) for s in (renders, other)}
    template.write_text("<p>{{ x }} !</p>\n")
    assert digest((root, renders)) != before[renders]
    assert digest((root, other)) == before[other]


def test_the_on_disk_cache_gives_the_same_digest(package, tmp_path, monkeypatch):
    """Computed, read from the cache, and without a cache: one digest."""
    fresh = digest(package)
    assert any((tmp_path / "cache").rglob("*.json"))
    assert digest(package) == fresh  # from the cache
    monkeypatch.setenv("BDFT_CODE_CACHE", "off")
    assert digest(package) == fresh


def test_an_unreadable_module_is_a_clear_error(package):
    root, _ = package
    write(root / "sub" / "c.py", "def h(x:\n")
    with pytest.raises(ValueError, match=r"c\.py is not valid Python"):
        digest(package)


def test_the_projects_scripts_import_what_they_run():
    identify = codeversion.imported_modules(str(SCRIPTS / "identify_batch.py"))
    assert {"bdft", "bdft.participant", "bdft.fit", "bdft.frf", "bdft.io", "bdft.runtime"} \
        <= set(identify)
    assert "bdft.report" not in identify and "bdft.stats" not in identify
    for script in ("analyse_participant.py", "cost_comparison.py", "build_models.py"):
        assert "bdft.fit" in codeversion.imported_modules(str(SCRIPTS / script)), script
    # the report imports its sections on first use: all of them count, the fit does not
    report = codeversion.imported_modules(str(SCRIPTS / "html_report.py"))
    assert {"bdft.report.page", "bdft.report.sections.headline"} <= set(report)
    assert "bdft.fit" not in report and "bdft.participant" not in report
    assert "bdft.fit" not in codeversion.imported_modules(str(SCRIPTS / "test_hypotheses.py"))


def test_the_module_imports_no_numeric_stack():
    """The Snakefile imports it while it builds the DAG: standard library only, no other bdft
    module imported (checked in a fresh interpreter)."""
    code = ("import sys; from bdft import codeversion; "
            f"codeversion.code_digest({str(SCRIPTS / 'identify_batch.py')!r}); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('numpy', 'pandas', 'scipy', 'matplotlib', 'jinja2', 'bdft')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "['bdft', 'bdft.codeversion']"


def test_every_rules_digest_is_quick_in_a_fresh_process():
    """What the DAG build pays: every script's digest in a new process (its cache per process
    empty; the on-disk cache warm, as after any previous run). Under 0.3 s."""
    code = ("import glob, time; t = time.perf_counter(); from bdft import codeversion; "
            f"[codeversion.code_digest(s) for s in glob.glob({str(SCRIPTS / '*.py')!r})]; "
            "print(time.perf_counter() - t)")
    run = [sys.executable, "-c", code]
    subprocess.run(run, capture_output=True, text=True, check=True)  # warms the disk cache
    seconds = min(float(subprocess.run(run, capture_output=True, text=True, check=True).stdout)
                  for _ in range(3))
    assert seconds < 0.3, seconds

