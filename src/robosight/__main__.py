import sys

from robosight.cli import main

sys.exit(main())
