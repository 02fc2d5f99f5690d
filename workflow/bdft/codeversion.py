"""The code a workflow job runs, as a digest: its script and the `bdft` modules it imports.

Every rule of the workflow runs a script (workflow/scripts); the script imports modules of this
package, which import others. Snakemake reruns a job when its params change, so each rule
declares, as a param, the digest :func:`code_digest` of its script and of every `bdft` module
the script imports, directly or through the package's own imports (:func:`imported_modules`).
An edit of bdft/fit.py then reruns the jobs whose scripts import fit (and, through their
outputs, what is downstream of them), and no other.

The digest is of the code, not of the text: each file is parsed (:mod:`ast`) and its syntax
tree dumped without positions and without docstrings (module, class, function), so a comment,
a docstring or a reformatting changes nothing (:func:`normalised_code`).

The Snakefile imports this module while it builds the DAG: it uses the standard library only,
never imports another `bdft` module (it reads their files), and caches per process
(functools.cache). Parsing the package takes about 0.7 s, so what one file's parse gives
(:func:`file_summary`: its normalised code's sha256 and its import statements) is also kept on
disk, content-addressed (the sha256 of the file's bytes and the Python version name the entry),
in ``$XDG_CACHE_HOME/bdft/code`` (else ``~/.cache/bdft/code``; ``BDFT_CODE_CACHE=DIR``
elsewhere, ``BDFT_CODE_CACHE=off`` none): a DAG build then reads the files and hashes their
bytes only (about 0.04 s for every rule). An entry is never stale (another content is another
entry), and a cache that cannot be written is skipped.
"""

from __future__ import annotations

import ast
import hashlib
import json
import os
import sys
from functools import cache

PACKAGE = "bdft"
# the package whose modules are digested: the one this module belongs to, which is the `bdft`
# the Snakefile imported (and that its jobs import, from the same Python path)
PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
# hex digits of the sha256 kept in the param
DIGEST_LENGTH = 16
# files of the package that a module reads as code: module -> folder of the package (its files'
# bytes count, with their names); the report's Jinja2 templates (bdft.report.blocks loads them)
PACKAGE_DATA = {"bdft.report.blocks": "templates"}


# the version of what a cache entry holds (change it when normalised_code or _import_records do)
SUMMARY_FORMAT = 1


def normalised_code(tree: ast.Module) -> str:
    """The code of a parsed file without what does not run: ``ast.dump`` of the tree without
    line and column numbers (so comments and formatting are gone already) and without the
    docstrings of the module, its classes and functions. Changes ``tree``."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                node.body = body[1:]
    return ast.dump(tree, include_attributes=False)


def _import_records(tree: ast.Module) -> tuple[list, bool]:
    """Every import statement of ``tree``, anywhere in it (an import inside a function runs when
    the job calls it), as ``["import", name]`` or ``["from", level, module, [names]]``; and
    whether the code imports by name at run time (``importlib.import_module``, ``__import__``)."""
    records, dynamic = [], False
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            records += [["import", alias.name] for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            records.append(["from", node.level, node.module or "", [a.name for a in node.names]])
        elif isinstance(node, ast.Call):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            dynamic |= name in ("import_module", "__import__")
    return records, dynamic


def _cache_dir() -> str | None:
    setting = os.environ.get("BDFT_CODE_CACHE")
    if setting == "off":
        return None
    if setting:
        return setting
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "bdft", "code")


@cache
def file_summary(path: str) -> dict:
    """What the digest needs of one Python file: ``{"code": sha256 of its normalised code,
    "imports": its import records, "dynamic": bool}`` (cached per process and on disk)."""
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as error:
        raise ValueError(f"code digest: cannot read {path}: {error}") from None
    key = hashlib.sha256(
        f"{SUMMARY_FORMAT} {sys.implementation.cache_tag}\0".encode() + data).hexdigest()
    folder = _cache_dir()
    entry = os.path.join(folder, key[:2], f"{key}.json") if folder else None
    if entry:
        try:
            with open(entry, encoding="utf-8") as fh:
                return json.load(fh)
        except (OSError, ValueError):
            pass
    try:
        tree = ast.parse(data, filename=path)
    except (SyntaxError, ValueError) as error:
        raise ValueError(f"code digest: {path} is not valid Python: {error}") from None
    imports, dynamic = _import_records(tree)
    summary = {"code": hashlib.sha256(normalised_code(tree).encode()).hexdigest(),
               "imports": imports, "dynamic": dynamic}
    if entry:
        try:
            os.makedirs(os.path.dirname(entry), exist_ok=True)
            partial = f"{entry}.{os.getpid()}.tmp"
            with open(partial, "w", encoding="utf-8") as fh:
                json.dump(summary, fh)
            os.replace(partial, entry)
        except OSError:
            pass  # a read-only cache: computed again next time
    return summary


def module_file(name: str, package_dir: str = PACKAGE_DIR, package: str = PACKAGE) -> str | None:
    """The file of module ``name`` of the package (``bdft.report`` -> report/__init__.py,
    ``bdft.fit`` -> fit.py), or None when the package has no such module."""
    parts = name.split(".")
    if parts[0] != package:
        return None
    base = os.path.join(package_dir, *parts[1:])
    candidates = [base + ".py"] if len(parts) > 1 else []
    for path in [*candidates, os.path.join(base, "__init__.py")]:
        if os.path.isfile(path):
            return path
    return None


def _with_parents(name: str) -> set[str]:
    """``bdft.report.page`` and the packages that importing it runs: bdft, bdft.report."""
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts) + 1)}


def _submodules(name: str, package_dir: str, package: str) -> set[str]:
    """Every module under package ``name`` (its subpackages' too)."""
    root = os.path.dirname(module_file(name, package_dir, package))
    found = set()
    for folder, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if os.path.isfile(os.path.join(folder, d, "__init__.py")))
        rel = os.path.relpath(folder, root)
        prefix = name if rel == "." else f"{name}.{rel.replace(os.sep, '.')}"
        found |= {prefix if f == "__init__.py" else f"{prefix}.{f[:-3]}"
                  for f in files if f.endswith(".py")}
    return found


def _imports(summary: dict, module: str | None, is_package: bool, package_dir: str,
             package: str) -> set[str]:
    """Names of the package's modules that a file imports (its summary): the modules named and
    the packages their import runs. ``module`` is the file's own name (None for a script), for
    its relative imports. A module of the package that imports by name at run time (bdft.report
    imports its submodules on first use) counts with every module of its package."""
    found: set[str] = set()

    def add(name: str) -> None:
        if module_file(name, package_dir, package) is not None:
            found.update(_with_parents(name))

    for record in summary["imports"]:
        if record[0] == "import":
            if record[1].split(".")[0] == package:
                add(record[1])
            continue
        _, level, name, names = record
        if level:
            if module is None:
                continue  # a script is not in the package
            parent = module.split(".") if is_package else module.split(".")[:-1]
            parent = parent[: len(parent) - (level - 1)]
            base = ".".join(parent + ([name] if name else []))
        else:
            base = name
        if base.split(".")[0] != package:
            continue
        add(base)
        for alias in names:
            if alias != "*":
                add(f"{base}.{alias}")  # a submodule (else a name defined in the module)
    if summary["dynamic"] and module is not None:
        home = module if is_package else module.rpartition(".")[0]
        for name in _submodules(home, package_dir, package):
            found.update(_with_parents(name))
    return found


@cache
def _module_imports(name: str, package_dir: str, package: str) -> frozenset[str]:
    path = module_file(name, package_dir, package)
    return frozenset(_imports(file_summary(path), name, path.endswith("__init__.py"),
                              package_dir, package))


@cache
def _script_modules(path: str, package_dir: str, package: str) -> tuple[str, ...]:
    todo = _imports(file_summary(path), None, False, package_dir, package)
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo |= _module_imports(name, package_dir, package) - seen
    return tuple(sorted(seen))


def imported_modules(script: str, package_dir: str = PACKAGE_DIR,
                     package: str = PACKAGE) -> tuple[str, ...]:
    """Every module of the package that ``script`` imports, directly or through the modules'
    own imports (absolute and relative, at the top or inside functions), with the packages
    that importing them runs (bdft, bdft.report, ...), sorted."""
    return _script_modules(os.path.abspath(script), os.path.abspath(package_dir), package)


@cache
def _data_digest(folder: str) -> str:
    """sha256 of the files under ``folder``: their paths (relative) and bytes."""
    sha = hashlib.sha256()
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        for name in sorted(files):
            path = os.path.join(root, name)
            with open(path, "rb") as fh:
                sha.update(f"\0{os.path.relpath(path, folder)}\0".encode() + fh.read())
    return sha.hexdigest()


@cache
def code_digest(script: str, package_dir: str = PACKAGE_DIR, package: str = PACKAGE) -> str:
    """The code version of the job that runs ``script``, as a rule's param: the sha256 (first
    16 hex digits) of the normalised code of the script and of each module of
    :func:`imported_modules` with its name (and of the files of :data:`PACKAGE_DATA` that an
    imported module reads: the report's templates), written so that the reason of a rerun says what it
    is: ``"code 0123456789abcdef: identify_batch.py and 9 bdft modules"``. Comments,
    docstrings and formatting do not change it; the files' location and modification times
    do not either."""
    script = os.path.abspath(script)
    package_dir = os.path.abspath(package_dir)
    modules = _script_modules(script, package_dir, package)
    sha = hashlib.sha256(b"script\0" + file_summary(script)["code"].encode())
    for name in modules:
        code = file_summary(module_file(name, package_dir, package))["code"]
        sha.update(f"\0{name}\0{code}".encode())
        if name in PACKAGE_DATA:
            sha.update(_data_digest(os.path.join(package_dir, PACKAGE_DATA[name])).encode())
    digest = sha.hexdigest()[:DIGEST_LENGTH]
    return f"code {digest}: {os.path.basename(script)} and {len(modules)} {package} modules"
