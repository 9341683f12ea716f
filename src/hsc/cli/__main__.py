"""``python -m hsc.cli``: the ``hsc`` command."""

from hsc.cli import main

raise SystemExit(main())
