"""``python -m asapcore.cli``: the Qt-free command line."""
import sys

from . import main

sys.exit(main())
