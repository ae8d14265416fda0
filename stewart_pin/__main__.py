import sys

from stewart_pin.cli import main

sys.exit(main())
