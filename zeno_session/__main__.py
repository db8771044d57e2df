"""`python -m zeno_session` is the same as the `zeno-session` command."""

from zeno_session.cli.main import main

raise SystemExit(main())
