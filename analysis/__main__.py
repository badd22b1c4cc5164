"""``python -m analysis EXPORT.csv --out DIR``: the analysis without the service installed."""

from analysis.cli import main

raise SystemExit(main())
