"""The live scope: a read-only web page with scrolling plots of a running daemon.

It runs in its own process (``furuta-rt scope``), observes the daemon's
shared-memory log ring read-only (``fr_ring_observe``: the segment is mapped
PROT_READ, so it cannot consume, block or write anything the loop uses) and
asks the control socket for ``status`` only (once a second).  Frames go to
each browser at a fixed display rate through a bounded queue: a slow browser
loses frames (counted), the loop loses nothing.  Needs the ``[scope]`` extra
(aiohttp).
"""

from __future__ import annotations

from furuta_rt.scope.frames import SIGNALS, FrameBuilder  # noqa: F401  (numpy only)
