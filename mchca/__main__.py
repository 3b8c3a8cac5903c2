"""``python -m mchca`` runs the command line."""

from mchca._cli import main

raise SystemExit(main())
