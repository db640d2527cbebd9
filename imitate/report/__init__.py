"""The report: Tables 1-3, bands, figures, curves, aggregates, studies, accounting, diagnoses.

Reads ``results/`` and writes ``results/report/``.  May import every layer below the sweep;
the table, figure and writer modules stay free of torch (pandas and matplotlib only).
"""
