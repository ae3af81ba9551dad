# The build is declared in pyproject.toml; this file exists only for what
# setuptools cannot take from it: the cffi out-of-line API-mode module
# (cffi_modules) and the simulated Sensoray board, a plain shared library that
# the s626 backend dlopen()s in place of comedilib (csrc/simboard/); and the
# shipped configs, copied into the package as furuta_rt/configs/ so that
# `furuta-rt report` finds the paper configs in a non-editable install (an
# editable install reads them from the source tree's configs/).
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py


class build_py_with_configs(build_py):
    def run(self) -> None:
        super().run()
        src = Path(__file__).resolve().parent / "configs"
        if self.editable_mode or not src.is_dir():
            return
        dst = Path(self.build_lib) / "furuta_rt" / "configs"
        for f in src.rglob("*.yaml"):
            out = dst / f.relative_to(src)
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(f, out)


SIMBOARD = [
    "csrc/simboard/board.c",
    "csrc/simboard/comedilib.c",
    "csrc/simboard/s626_driver.c",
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

setup(
    cffi_modules=["furuta_rt/_build.py:ffibuilder"],
    ext_modules=ext_modules,
    cmdclass={"build_py": build_py_with_configs},
)
