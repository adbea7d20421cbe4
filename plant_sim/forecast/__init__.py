"""PV and load forecasts as the controller receives them: perfect and with errors."""
