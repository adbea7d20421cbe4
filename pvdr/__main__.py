"""``python -m pvdr`` = the ``pvdr`` command line."""

from pvdr.cli import app

app(prog_name="pvdr")
