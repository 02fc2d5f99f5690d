"""The house's shape: no import circle between two bdft modules, workflow/scripts/ holds the
rules' scripts only, and docs/ARCHITECTURE.md's module and rule tables match the code."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "workflow" / "bdft"


def bdft_modules() -> dict[str, Path]:
    """Dotted name -> file of every module of the bdft package (``bdft.figures.common`` etc.;
    a package is its ``__init__``)."""
    modules = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(["bdft", *parts])] = path
    return modules


def _resolve(name: str, modules) -> str | None:
    """The bdft module that importing ``name`` names: itself, else its nearest enclosing
    module (``bdft.fit.fit_frf`` -> ``bdft.fit``); None outside bdft."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in modules:
            return candidate
        parts.pop()
    return None


def imported_modules(module: str, path: Path, modules) -> set[str]:
    """The bdft modules that ``module`` imports anywhere in its file (module level or inside a
    function): ``import bdft.x``, ``from bdft import x``, ``from bdft.x import y`` and relative
    imports (``from . import x``, ``from .x import y``)."""
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = module.split(".") if is_package else module.split(".")[:-1]
                package = package[: len(package) - (node.level - 1)]
                base = ".".join([*package, *([base] if base else [])])
            # ``from bdft import fit`` names the module bdft.fit; ``from bdft.fit import x``
            # names bdft.fit (x is no module of its own)
            names = [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            target = _resolve(name, modules)
            if target is not None and target != module:
                found.add(target)
    return found


def import_graph() -> dict[str, set[str]]:
    modules = bdft_modules()
    return {name: imported_modules(name, path, modules) for name, path in modules.items()}


def mutual_imports(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    return sorted({tuple(sorted((a, b))) for a, targets in graph.items() for b in targets
                   if a in graph.get(b, set())})


def test_import_graph_sees_every_kind_of_import(tmp_path):
    modules = {"bdft": tmp_path / "__init__.py", "bdft.a": tmp_path / "a.py",
               "bdft.b": tmp_path / "b.py", "bdft.c": tmp_path / "c.py",
               "bdft.pkg": tmp_path / "pkg" / "__init__.py",
               "bdft.pkg.d": tmp_path / "pkg" / "d.py"}
    (tmp_path / "pkg").mkdir()
    for path in modules.values():
        path.write_text("")
    modules["bdft.a"].write_text(
        "from bdft import b\nimport bdft.c\n\ndef f():\n    from bdft.pkg.d import g\n")
    modules["bdft.pkg.d"].write_text("from . import b_not_here\nfrom ..a import thing\n")
    graph = {name: imported_modules(name, path, modules) for name, path in modules.items()}
    assert graph["bdft.a"] == {"bdft.b", "bdft.c", "bdft.pkg.d"}
    assert graph["bdft.pkg.d"] == {"bdft.pkg", "bdft.a"}
    assert mutual_imports(graph) == [("bdft.a", "bdft.pkg.d")]


def test_no_two_bdft_modules_import_each_other():
    graph = import_graph()
    assert "bdft.fit" in graph and "bdft.identification" in graph
    pairs = mutual_imports(graph)
    assert not pairs, "bdft modules that import each other: " + ", ".join(
        f"{a} <-> {b}" for a, b in pairs)


RULES = ROOT / "workflow" / "rules"


def rule_scripts() -> set[str]:
    """The files that the rules' ``script:`` directives name (``"../scripts/x.py"``, on the
    directive's line or the next), relative to the repository."""
    named = set()
    for smk in sorted(RULES.glob("*.smk")):
        lines = smk.read_text().splitlines()
        for i, line in enumerate(lines):
            if line.strip().startswith("script:"):
                rest = line.split("script:", 1)[1].strip() or (
                    lines[i + 1].strip() if i + 1 < len(lines) else "")
                path = (smk.parent / rest.strip("\"'")).resolve()
                named.add(str(path.relative_to(ROOT)))
    return named


def test_every_file_in_workflow_scripts_is_a_rules_script():
    named = rule_scripts()
    assert "workflow/scripts/simulate_cohort.py" in named
    files = {str(p.relative_to(ROOT)) for p in (ROOT / "workflow" / "scripts").iterdir()
             if p.is_file()}
    assert not files - named, (f"in workflow/scripts/ but no rule's script: "
                               f"{sorted(files - named)} (programs no rule runs go to tools/)")
    assert not named - files, f"rules name scripts that do not exist: {sorted(named - files)}"


ARCHITECTURE = ROOT / "docs" / "ARCHITECTURE.md"


def markdown_table(heading: str) -> list[list[str]]:
    """The rows (cells without their backticks) of the first table under the ``## heading``
    of docs/ARCHITECTURE.md whose title starts with ``heading``."""
    lines = ARCHITECTURE.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"## {heading}"))
    rows, seen = [], False
    for line in lines[start + 1:]:
        if line.startswith("## "):
            break
        if line.startswith("|"):
            seen = True
            cells = [c.strip().replace("`", "") for c in line.strip().strip("|").split("|")]
            if not set("".join(cells)) <= set("-: "):
                rows.append(cells)
        elif seen:
            break
    return rows[1:]  # without the header


def package_modules() -> set[str]:
    """The modules of workflow/bdft/: its .py files and its packages (a package is one entry)."""
    return ({p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}
            | {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()})


def smk_rules() -> dict[str, str]:
    """rule name -> the file of workflow/rules/ that defines it."""
    rules = {}
    for smk in sorted(RULES.glob("*.smk")):
        for line in smk.read_text().splitlines():
            m = re.match(r"^\s*(?:local)?(?:rule|checkpoint) (\w+):", line)
            if m:
                rules[m.group(1)] = smk.name
    return rules


def test_architecture_module_table_lists_every_bdft_module():
    documented = [row[0].rstrip("/") for row in markdown_table("Package `bdft`")]
    assert len(documented) == len(set(documented)), "a module listed twice"
    modules = package_modules()
    assert {"fit", "identification", "figures"} <= modules
    assert not modules - set(documented), (
        f"modules missing in docs/ARCHITECTURE.md: {sorted(modules - set(documented))}")
    assert not set(documented) - modules, f"no such module: {sorted(set(documented) - modules)}"


def test_architecture_rule_table_lists_every_rule_with_its_file():
    documented = {row[0]: row[1] for row in markdown_table("Rules")}
    rules = smk_rules()
    assert len(rules) > 20
    assert not rules.keys() - documented.keys(), (
        f"rules missing in docs/ARCHITECTURE.md: {sorted(rules.keys() - documented.keys())}")
    assert not documented.keys() - rules.keys(), (
        f"no such rule: {sorted(documented.keys() - rules.keys())}")
    wrong = {r: (documented[r], f) for r, f in rules.items() if documented[r] != f}
    assert not wrong, f"rules listed with the wrong file (docs, actual): {wrong}"
