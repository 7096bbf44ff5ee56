"""``python -m cosim``."""
import sys

from .cli import main

sys.exit(main())
