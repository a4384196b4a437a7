"""Real2Sim: fitting the simulated cloth to a demonstration, and the detector data it needs."""
