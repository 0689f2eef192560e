import sys

from jismpc.app.cli import main

sys.exit(main())
