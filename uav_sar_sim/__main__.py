"""``python -m uav_sar_sim``: run the simulator as a MAVLink vehicle (``mavlink.cli``)."""

import sys

from .mavlink.cli import main

sys.exit(main())
