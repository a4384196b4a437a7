"""Perception: tie segmentation, frame-to-frame matching, lifting to 3-D."""
