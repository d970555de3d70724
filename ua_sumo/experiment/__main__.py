import sys

from ua_sumo.experiment.cli import main

sys.exit(main())
