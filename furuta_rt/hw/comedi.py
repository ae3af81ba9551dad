"""A minimal comedilib binding through ctypes: the simulated board's library
by default, or any libcomedi.so.0.  For the tests and tools that look at a
board from Python (the real backend is C: csrc/backend_s626.c)."""

from __future__ import annotations

import ctypes
from typing import Iterable, List, Optional, Sequence, Tuple

from furuta_rt.hw.simboard import ComediInsn, ComediInsnlist, PathLike, library_path


class ComediError(OSError):
    """A comedilib call returned an error (comedi_errno() in ``.errno``)."""


class Comedi:
    """comedilib through ctypes: the simulated board's library by default, or any
    library with the comedilib ABI (e.g. ``libcomedi.so.0``).  One instance is
    one comedi_open()."""

    def __init__(self, device: str = "/dev/comedi0", lib_path: Optional[PathLike] = None) -> None:
        self.lib = _comedi_lib(str(lib_path) if lib_path is not None else str(library_path()))
        self.dev = self.lib.comedi_open(device.encode())
        if not self.dev:
            raise self._error(f"comedi_open({device})")

    def _error(self, what: str) -> ComediError:
        e = self.lib.comedi_errno()
        msg = self.lib.comedi_strerror(e)
        return ComediError(e, f"{what}: {msg.decode() if msg else e}")

    def errno(self) -> int:
        return self.lib.comedi_errno()

    def close(self) -> None:
        if self.dev:
            self.lib.comedi_close(self.dev)
            self.dev = None

    def __enter__(self) -> Comedi:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def lock(self, subdev: int) -> None:
        if self.lib.comedi_lock(self.dev, subdev) != 0:
            raise self._error(f"comedi_lock({subdev})")

    def unlock(self, subdev: int) -> None:
        if self.lib.comedi_unlock(self.dev, subdev) != 0:
            raise self._error(f"comedi_unlock({subdev})")

    def data_read(self, subdev: int, chan: int, rng: int = 0, aref: int = 0) -> int:
        v = ctypes.c_uint()
        if self.lib.comedi_data_read(self.dev, subdev, chan, rng, aref, ctypes.byref(v)) != 1:
            raise self._error(f"comedi_data_read({subdev}, {chan})")
        return v.value

    def data_write(self, subdev: int, chan: int, value: int, rng: int = 0, aref: int = 0) -> None:
        if self.lib.comedi_data_write(self.dev, subdev, chan, rng, aref, value) != 1:
            raise self._error(f"comedi_data_write({subdev}, {chan}, {value})")

    def insnlist(
        self, insns: Iterable[Tuple[int, int, int, Sequence[int]]]
    ) -> Tuple[int, List[List[int]]]:
        """Run [(insn, subdev, chanspec, data)] as one comedi_do_insnlist; returns
        (its return value, the data arrays after the call).  Does not raise: a
        failed list returns -1 (see :meth:`errno`)."""
        items = list(insns)
        arr = (ComediInsn * max(len(items), 1))()
        bufs = []
        for i, (code, subdev, chanspec, data) in enumerate(items):
            buf = (ctypes.c_uint * max(len(data), 1))(*data)
            bufs.append((buf, len(data)))
            arr[i].insn, arr[i].n = code, len(data)
            arr[i].data = ctypes.cast(buf, ctypes.POINTER(ctypes.c_uint))
            arr[i].subdev, arr[i].chanspec = subdev, chanspec
        il = ComediInsnlist(len(items), ctypes.cast(arr, ctypes.POINTER(ComediInsn)))
        ret = self.lib.comedi_do_insnlist(self.dev, ctypes.byref(il))
        return ret, [list(b[:n]) for b, n in bufs]

    def n_subdevices(self) -> int:
        return self.lib.comedi_get_n_subdevices(self.dev)

    def subdevice_type(self, subdev: int) -> int:
        return self.lib.comedi_get_subdevice_type(self.dev, subdev)

    def n_channels(self, subdev: int) -> int:
        return self.lib.comedi_get_n_channels(self.dev, subdev)

    def maxdata(self, subdev: int, chan: int = 0) -> int:
        return self.lib.comedi_get_maxdata(self.dev, subdev, chan)


_comedi_libs: dict = {}


def _comedi_lib(path: str) -> ctypes.CDLL:
    lib = _comedi_libs.get(path)
    if lib is not None:
        return lib
    lib = ctypes.CDLL(path, use_errno=True)
    vp, u, i = ctypes.c_void_p, ctypes.c_uint, ctypes.c_int
    protos = {
        "comedi_open": (vp, [ctypes.c_char_p]),
        "comedi_close": (i, [vp]),
        "comedi_lock": (i, [vp, u]),
        "comedi_unlock": (i, [vp, u]),
        "comedi_do_insnlist": (i, [vp, ctypes.POINTER(ComediInsnlist)]),
        "comedi_data_read": (i, [vp, u, u, u, u, ctypes.POINTER(ctypes.c_uint)]),
        "comedi_data_write": (i, [vp, u, u, u, u, ctypes.c_uint]),
        "comedi_get_maxdata": (ctypes.c_uint, [vp, u, u]),
        "comedi_get_n_subdevices": (i, [vp]),
        "comedi_get_subdevice_type": (i, [vp, u]),
        "comedi_get_n_channels": (i, [vp, u]),
        "comedi_errno": (i, []),
        "comedi_strerror": (ctypes.c_char_p, [i]),
    }
    for name, (res, args) in protos.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    _comedi_libs[path] = lib
    return lib
