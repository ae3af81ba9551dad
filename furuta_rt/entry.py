"""The console script and ``python -m furuta_rt``.

The command line's modules import the C core at import time, and the core
refuses a stale build (furuta_rt/_srchash.py) with an ImportError; that
error would come before the command line could report it, as a traceback.
This entry imports the command line inside a guard and says it in one line,
exit status 2, before anything runs.
"""

from __future__ import annotations

import sys

from furuta_rt._srchash import StaleBuildError


def main() -> None:
    try:
        from furuta_rt.cli import entry
    except StaleBuildError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    entry()
