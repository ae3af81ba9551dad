"""python -m furuta_rt.cli: the command line."""

from furuta_rt.cli import main

main()
