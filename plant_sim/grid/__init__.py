"""The low-voltage grid: feeder model and files, cable types, rooftop geometry, AC power flow."""
