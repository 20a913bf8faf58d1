"""Lock-step trials: one operator, plant and guidance engine stepped together (for training data and studies); no bus."""
