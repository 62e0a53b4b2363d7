"""`python -m papilio.cli`: the `papilio` command."""

import sys

from papilio.cli.app import main

sys.exit(main())
