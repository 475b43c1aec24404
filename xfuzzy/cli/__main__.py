"""``python -m xfuzzy.cli``: the ``xfuzzy`` command."""

import sys

from xfuzzy.cli import main

sys.exit(main())
