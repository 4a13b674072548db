"""``python -m agents.fly POLICY --endpoint ...``: the same as ``uav-sar-agent fly``."""

from agents.fly.policy_flight import main

raise SystemExit(main())
