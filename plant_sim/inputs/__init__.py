"""The simulator's inputs: reference year, user data, gaps, disaggregation, hot water, minute PV per bus."""
