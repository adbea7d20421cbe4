"""The controllable devices at the households: electric water heaters."""
