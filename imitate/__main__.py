"""``python -m imitate`` runs the command-line interface."""

from imitate.cli.app import main_entry

main_entry()
