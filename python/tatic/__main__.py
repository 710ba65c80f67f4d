import sys

from tatic.cli import main

sys.exit(main())
