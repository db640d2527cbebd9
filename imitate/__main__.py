"""``python -m imitate`` runs the command-line interface."""

from imitate.cli import app

app()
