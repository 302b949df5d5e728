"""Evaluation: datasets and splits, metrics, temporal smoothing, grid search, learning curves, reports."""
