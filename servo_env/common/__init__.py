"""Shared helpers: array namespaces, argument checks, Ray cluster tasks and atomic file writes."""
