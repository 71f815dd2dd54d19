"""``python -m coupling`` is the ``insitu`` command."""
import sys

from .cli import main

sys.exit(main())
