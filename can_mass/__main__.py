import sys

from can_mass.cli import main

sys.exit(main())
