"""The `grasplook` vision subcommands (dataset, train, evaluate, export) run in-process, for tests."""

import argparse


def run_cli(argv) -> int:
    """Parse *argv* as the vision subcommands' arguments and run the chosen one; its exit code."""
    from grasplook.vision.training.cli import add_commands

    p = argparse.ArgumentParser()
    add_commands(p.add_subparsers(dest="command"))
    args = p.parse_args(list(argv))
    return args.func(args)
