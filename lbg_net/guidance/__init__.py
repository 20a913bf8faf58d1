"""Guidance engines: features, the inference engine and the wheel, stylus and drilling guidance laws' engines; imports models, control, sim and bus only."""
