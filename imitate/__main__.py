"""``python -m imitate`` runs the command-line interface."""

from imitate.cli.app import app

app()
