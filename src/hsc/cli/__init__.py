"""Command line ``hsc``: one module per subcommand (or small group of them), ``common`` for what they
share and ``entry`` for the parser, the logging handler and the one-line errors.

``hsc cost`` (breakdown of H), ``hsc spheres``, ``hsc layout init``, ``hsc trial``, ``hsc study``,
``hsc analyze``, ``hsc export``, ``hsc compile``, ``hsc teleop``, ``hsc run``, ``hsc sim-robot`` and
``hsc sim-device``.
"""

from __future__ import annotations

from hsc.cli.entry import EXAMPLES, build_parser, configure_logging, main

__all__ = ["EXAMPLES", "build_parser", "configure_logging", "main"]
