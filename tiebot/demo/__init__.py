"""Scripted synthetic demonstrations (the pipeline's embedded default input)."""
