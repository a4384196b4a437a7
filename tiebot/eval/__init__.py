"""Evaluation: metrics against ground truth, tables and figures."""
