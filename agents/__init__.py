"""Training, evaluation, robustness sweeps and reports over any PolicyPredictor."""
