import sys

from rollers.cli import main

sys.exit(main())
