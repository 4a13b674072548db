"""``python -m agents.fly POLICY --endpoint ...``: the same as ``uav-sar-agent fly``."""

import sys

from agents.cli import main

raise SystemExit(main(["fly", *sys.argv[1:]]))
