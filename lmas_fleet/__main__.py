import sys

from lmas_fleet.cli import main

sys.exit(main())
