"""Hand-designed controllers: the paper's membership controller as an SB3 PolicyPredictor."""
