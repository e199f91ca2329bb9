import sys

from mowerd.cli import main

sys.exit(main())
