import sys

from sitl_shim.cli import main

sys.exit(main())
