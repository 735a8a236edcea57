"""``python -m liverfx``: the same as the ``liverfx`` command."""

import sys

from liverfx.cli import main

sys.exit(main())
