# The build is declared in pyproject.toml; this file exists only for what
# setuptools cannot take from it: the cffi out-of-line API-mode module
# (cffi_modules) and the simulated Sensoray board, a plain shared library that
# the s626 backend dlopen()s in place of comedilib (csrc/simboard/).
from pathlib import Path

from setuptools import Extension, setup

SIMBOARD = [
    "csrc/simboard/simboard.c",
    "csrc/model.c",
    "csrc/plant.c",
]

ext_modules = []
if Path(SIMBOARD[0]).exists():
    ext_modules.append(
        Extension(
            "furuta_rt._simboard",
            sources=SIMBOARD,
            include_dirs=["csrc", "csrc/simboard"],
            extra_compile_args=["-std=c11", "-O2", "-Wall", "-Wextra", "-D_GNU_SOURCE"],
            libraries=["m", "rt"],
        )
    )

setup(cffi_modules=["furuta_rt/_build.py:ffibuilder"], ext_modules=ext_modules)
