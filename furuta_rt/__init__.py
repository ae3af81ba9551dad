"""furuta-rt: real-time tracking control of a rotary (Furuta) pendulum.

The C core (``furuta_rt._core``, built by cffi from ``csrc/``) runs every
millisecond; this package configures it, supervises it and is its CLI
(``furuta_rt.cli``).  Importing the package does not load the C core.
"""
