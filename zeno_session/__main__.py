"""`python -m zeno_session` is the same as the `zeno-session` command."""

from zeno_session.cli.main import main

if __name__ == "__main__":
    raise SystemExit(main())
