"""`python -m dags_slam`: the same as the `dags-slam` command."""
import sys

from dags_slam.cli import main

sys.exit(main())
