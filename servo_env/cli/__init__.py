"""Command-line tools: ``python -m servo_env.cli.NAME`` (``servo-NAME`` once installed)."""
