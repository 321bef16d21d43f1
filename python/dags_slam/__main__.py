import sys

from dags_slam.cli import main

sys.exit(main())
