"""``python -m policy_runtime <command>``: the runtime-side commands as their own process."""

from policy_runtime.cli import main

raise SystemExit(main())
