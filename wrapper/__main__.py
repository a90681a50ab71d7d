"""`python -m granseg ...` is the `granseg` command."""
import sys

from .cli import main

sys.exit(main())
