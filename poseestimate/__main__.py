import sys

from poseestimate.cli import main

sys.exit(main())
