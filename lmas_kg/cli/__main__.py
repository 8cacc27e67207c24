"""`python -m lmas_kg.cli ...` is `lmas ...`."""

import sys

from lmas_kg.cli.main import main

sys.exit(main())
