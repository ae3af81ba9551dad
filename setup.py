# The build is declared in pyproject.toml; this file exists only to hand the
# cffi out-of-line API-mode module to setuptools (cffi_modules).
from setuptools import setup

setup(cffi_modules=["furuta_rt/_build.py:ffibuilder"])
