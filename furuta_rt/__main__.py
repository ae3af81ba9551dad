"""python -m furuta_rt: the command line."""

from furuta_rt.entry import main

main()
