"""python -m furuta_rt: the command line."""

from furuta_rt.cli import entry

entry()
