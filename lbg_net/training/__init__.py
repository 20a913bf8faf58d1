"""Training skill models from simulated expert demonstrations (chapters 2 and 4); imports trials and below."""
