"""Figures in the style of the thesis (matplotlib, written as PNG, no display needed)."""
