"""Evaluation: image-space metrics, frame evaluation, sweeps, reports and plots."""
