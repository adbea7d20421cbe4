"""Studies of the feeder: DACHCZ hosting capacity, the derived backflow limit, the feeder report."""
