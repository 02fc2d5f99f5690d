# Software of every rule, for `snakemake --software-deployment-method conda`.
# `make all` does not use conda: it installs the same packages into .venv from pyproject.toml.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - numpy>=1.26
  - pandas>=2.1
  - scipy>=1.11
  - statsmodels>=0.14
  - seaborn>=0.13
  - matplotlib>=3.8
  - pyyaml>=6
  - jinja2>=3.1
  - pip
  - pip:
      - -e ../..
