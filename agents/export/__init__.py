"""Exporting fin-env controllers off Python: the on-board pipeline and the membership controller in C."""
