"""``python -m autopilot`` is the ``autopilot`` service."""

from autopilot.service.main import main

raise SystemExit(main())
