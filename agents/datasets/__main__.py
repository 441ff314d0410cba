"""``python -m agents.datasets``: see ``agents.datasets.build``."""

from agents.datasets.build import main

raise SystemExit(main())
