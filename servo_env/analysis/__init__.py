"""Analyses of the plant: Bode plots, periodic steady state, resonance, zone and ablation."""
