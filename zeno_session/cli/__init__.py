"""Command-line interface (SPEC §10): one module per subcommand, each with `register(sub)`.

A subcommand module defines `register(subparsers) -> argparse.ArgumentParser`, which adds its
parser and sets `func=run`, where `run(args) -> int`. Heavy imports happen inside `run`, so
`zeno-session --help` stays fast.
"""
