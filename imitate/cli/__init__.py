"""The interface: the typer app.  It parses, calls the layers below, and prints.

Nothing imports ``imitate.cli``; stage imports sit inside command bodies so that
``imitate --help`` stays fast.
"""
