# Software of every rule, for `snakemake --software-deployment-method conda`. Written by
# `make lock` (tools/pin_conda_env.py) from requirements.lock: the same versions as
# the .venv that `make all` installs. Do not edit by hand; change pyproject.toml and run
# `make lock`.
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - numpy==2.4.6
  - pandas==3.1.2
  - scipy==1.17.1
  - statsmodels==0.15.0
  - seaborn==0.13.2
  - matplotlib==3.11.2
  - pyyaml==6.0.5
  - jsonschema==4.26.0
  - jinja2==3.1.6
  - h5py==3.16.0
  - pyarrow==26.0.1
  - pip
  - pip:
      - snakemake==9.27.1
      - -e ../..
