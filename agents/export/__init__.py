"""Exporting fin-env controllers off Python.

Trained policies to ONNX and dependency-free C99 (float32, int8), the on-board pipeline and the membership
controller in C, and their footprint on the vehicle's ATmega2560.
"""
