"""``python -m mchca`` runs the command line."""

from mchca.cli.main import main

raise SystemExit(main())
