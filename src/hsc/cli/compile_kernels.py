"""``hsc compile``: the numerical kernels compiled into their disk cache."""

from __future__ import annotations

import argparse

EXAMPLES: dict[str, tuple[str, ...]] = {"compile": ("hsc compile",)}


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """``hsc compile``."""
    compile_ = sub.add_parser("compile", help="compile the numerical kernels into their disk cache (once, after "
                              "installing; make does it)")
    compile_.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hsc.precompile import compile_all

    for part, seconds in compile_all().items():
        print(f"  compiled the {part} kernels in {seconds:.1f} s")
    return 0
