"""The learned tuners: SB3 training, features extractor, callbacks, imitation and sweeps."""
