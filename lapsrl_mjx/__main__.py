import sys

from lapsrl_mjx.cli import main

sys.exit(main())
