import sys

from synsimplex.cli import main

sys.exit(main())
