import sys

from eventkit.cli import main

sys.exit(main())
