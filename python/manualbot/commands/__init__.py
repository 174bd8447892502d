"""Subcommands of the ``manualbot`` CLI, one module per pipeline stage."""
