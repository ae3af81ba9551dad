"""Hardware backends: the C plant ("sim"), the Sensoray 626 through comedi,
a microcontroller board over a serial link (or the emulated device), and the
Python side of the simulated Sensoray board."""
