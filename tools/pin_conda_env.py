"""Pin the rules' conda env (workflow/envs/bdft.yaml) to the versions of requirements.lock.

`make lock` runs it after refreshing the lock, so that `--software-deployment-method conda`
and `make all` run the same versions: every runtime dependency of pyproject.toml, pinned
exactly, from conda-forge (the package itself is installed into the env by pip).

Usage: python tools/pin_conda_env.py requirements.lock workflow/envs/bdft.yaml
"""

import argparse
import re
import tomllib
from pathlib import Path

HEADER = """\
# Software of every rule, for `snakemake --software-deployment-method conda`. Written by
# `make lock` (tools/pin_conda_env.py) from requirements.lock: the same versions as
# the .venv that `make all` installs. Do not edit by hand; change pyproject.toml and run
# `make lock`.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
"""


def locked_versions(lock_text: str) -> dict[str, str]:
    """name (lower case, '-' for '_') -> exact version, from a pip-compile/uv lock."""
    return {m[1].lower().replace("_", "-"): m[2]
            for m in re.finditer(r"^([A-Za-z0-9_.-]+)==([^ \\\n]+)", lock_text, flags=re.M)}


def runtime_dependencies(pyproject: Path) -> list[str]:
    deps = tomllib.loads(pyproject.read_text())["project"]["dependencies"]
    return [re.split(r"[<>=!~ \[]", d, maxsplit=1)[0].lower() for d in deps]


def main(lock: str, env: str) -> None:
    versions = locked_versions(Path(lock).read_text())
    root = Path(__file__).resolve().parents[1]
    lines = []
    for name in runtime_dependencies(root / "pyproject.toml"):
        if name not in versions:
            raise SystemExit(f"{lock}: no pin for {name}; run `make lock` again")
        if name != "snakemake":  # from PyPI below, as the package's own dependency
            lines.append(f"  - {name}=={versions[name]}")
    pip = [f"      - snakemake=={versions['snakemake']}", "      - -e ../.."]
    text = HEADER + "\n".join(lines + ["  - pip", "  - pip:", *pip]) + "\n"
    Path(env).write_text(text)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lock", help="the lock file (requirements.lock)")
    ap.add_argument("env", help="the conda env file to write (workflow/envs/bdft.yaml)")
    args = ap.parse_args()
    main(args.lock, args.env)
