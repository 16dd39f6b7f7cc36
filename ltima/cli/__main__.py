import sys

from ltima.cli import main

sys.exit(main())
