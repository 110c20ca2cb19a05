"""``python -m physguide_bringup.cli``: the physguide command line."""

from . import main

raise SystemExit(main())
