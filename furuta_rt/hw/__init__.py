"""Hardware backends: the C plant ("sim"), the Sensoray 626 through comedi,
and the Python side of the simulated Sensoray board."""
