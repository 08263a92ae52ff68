"""Compositions of the library for one job each (the demo now; arm, drone, alarm later)."""
