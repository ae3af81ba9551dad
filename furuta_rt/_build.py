"""The cffi builder (API mode, out-of-line) for the C core in ``csrc/``.

The C declarations are read from ``csrc/furuta.h``, the public contract of
the core, and from the public headers of the backends that have their own
(``HEADERS``), between their ``FR_CDEF_BEGIN`` and ``FR_CDEF_END`` markers.
"""

from __future__ import annotations

import importlib.util
import os
import shlex
import subprocess
import sysconfig
import tempfile
from pathlib import Path
from typing import List

from cffi import FFI

ROOT = Path(__file__).resolve().parent.parent
CSRC = ROOT / "csrc"

# Paths handed to setuptools must be relative to the project root.
_REL = os.path.relpath(CSRC, os.getcwd()) if Path.cwd() == ROOT else str(CSRC)


def read_cdef(header: Path = CSRC / "furuta.h") -> str:
    text = header.read_text()
    begin = text.index("/* FR_CDEF_BEGIN */") + len("/* FR_CDEF_BEGIN */")
    end = text.index("/* FR_CDEF_END */")
    return text[begin:end]


SOURCES = sorted(p.name for p in CSRC.glob("*.c"))
#: the public headers, the core's first (the others declare against it): the
#: two hardware backends (the Sensoray 626, the serial link), the modules with
#: their own contract: batch.h (sweeps), bench.h (tools/bench_core.py) and
#: vecenv.h (the vectorised environments, furuta_rt.envs; after batch.h),
#: action.h (the action slot of FR_CTRL_EXTERNAL, furuta_rt/rig)
HEADERS = (
    "furuta.h",
    "aio.h",
    "backend_s626.h",
    "backend_link.h",
    "batch.h",
    "bench.h",
    "vecenv.h",
    "action.h",
)


def _source_hash() -> str:
    """furuta_rt/_srchash.py, loaded by its path (the package is not
    importable while it is being built)."""
    spec = importlib.util.spec_from_file_location("_srchash", ROOT / "furuta_rt" / "_srchash.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return str(mod.source_hash(CSRC))


def _lto_flags() -> List[str]:
    """["-flto=auto"] if the compiler that builds the module can compile and
    link a shared object with it (GCC; a clang without the LLVM gold plugin
    or lld cannot), else []: link-time optimisation is a speed-up, never a
    reason for the build to fail on a fresh machine."""
    cc = shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc")
    with tempfile.TemporaryDirectory() as d:
        src = Path(d) / "lto.c"
        src.write_text("int fr_lto_probe(int x) { return x + 1; }\n")
        cmd = [
            *cc,
            "-O2",
            "-fPIC",
            "-shared",
            "-flto=auto",
            str(src),
            "-o",
            str(Path(d) / "lto.so"),
        ]
        try:
            ok = subprocess.run(cmd, capture_output=True, timeout=60).returncode == 0
        except (OSError, subprocess.SubprocessError):
            ok = False
    return ["-flto=auto"] if ok else []


LTO = _lto_flags()

#: the hash of the sources this build compiles, which the import checks against
#: the tree beside an editable install (furuta_rt/_srchash.py)
BUILD_HASH_CDEF = "const char *fr_build_source_hash(void);\n"

ffibuilder = FFI()
ffibuilder.cdef("".join(read_cdef(CSRC / h) for h in HEADERS) + BUILD_HASH_CDEF)
ffibuilder.set_source(
    "furuta_rt._core",
    "".join(f'#include "{h}"\n' for h in HEADERS)
    + f'const char *fr_build_source_hash(void) {{ return "{_source_hash()}"; }}\n',
    sources=[os.path.join(_REL, name) for name in SOURCES],
    include_dirs=[_REL],
    # hidden: the C core's functions are called only from within this module
    # (cffi's wrappers are compiled into it), so calls between its files go
    # direct instead of through the PLT (40 model calls per plant tick).
    # -flto: the small calls between files (the tick's safety checks, the
    # controller's table, the wrap of q2) are inlined as calls within one
    # file are; the same arithmetic (no FP contraction under -std=c11), 5 %
    # off a vector environment's tick (docs/benchmarks.md, "Environments");
    # left out where the compiler cannot (_lto_flags)
    extra_compile_args=[
        "-std=c11",
        "-O2",
        "-Wall",
        "-Wextra",
        "-fvisibility=hidden",
        *LTO,
    ],
    extra_link_args=["-O2", *LTO],
    libraries=["m", "pthread", "rt"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
