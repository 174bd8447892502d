import sys

from manualbot.cli import main

sys.exit(main())
