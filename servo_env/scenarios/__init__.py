"""Scenarios: what happens during an episode, their generators and scenario files."""
