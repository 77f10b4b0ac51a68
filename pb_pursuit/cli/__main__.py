"""``python -m pb_pursuit.cli``: the same as the `pb-pursuit` command."""
import sys

from pb_pursuit.cli import main

sys.exit(main())
