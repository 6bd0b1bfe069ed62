"""Subcommands of ``rollers``; each module defines ``register(subparsers)``."""
