"""Figures of the feeder, the PV forecasts and the PV minute models (matplotlib, imported only to draw)."""
