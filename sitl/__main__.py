"""``python -m sitl`` is ``autopilot-sitl``."""

from sitl.cli import main

raise SystemExit(main())
