"""Start this project's simulator as a separate process on loopback, for tools and tests.

It runs ``python -m uav_sar_sim ... --mavlink udpout:127.0.0.1:PORT`` in the
caller's working directory (relative paths in its arguments mean what they mean
to the caller) and so imports nothing of the simulator here: the agent meets it
only on MAVLink.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

REPO_ROOT = Path(__file__).resolve().parents[2]


def simulator_command(
    port: int,
    *args: str,
    log_level: str | None = "WARNING",
    local_port: int = 0,
    gcs: Sequence[str] = (),
) -> list[str]:
    """``python -m uav_sar_sim`` sending to ``127.0.0.1:port``, then ``args``.

    It takes commands on ``local_port`` (0: any free port), opens one more link
    (``--gcs``) to each endpoint of ``gcs``, and logs at ``log_level`` (None: the
    simulator's own default).
    """
    return [
        sys.executable,
        "-m",
        "uav_sar_sim",
        "--mavlink",
        f"udpout:127.0.0.1:{port}",
        "--local-port",
        str(local_port),
        *(["--log-level", log_level] if log_level is not None else []),
        *(word for endpoint in gcs for word in ("--gcs", endpoint)),
        *args,
    ]


def start_simulator(
    command: list[str], out: int | IO[Any], cwd: str | os.PathLike[str] | None = None
) -> subprocess.Popen:
    """Run ``command`` with this repository first on PYTHONPATH, stdout and stderr to ``out``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p)
    return subprocess.Popen(command, env=env, cwd=cwd, stdout=out, stderr=subprocess.STDOUT)


class SimProcess:
    """The simulator as a child process sending to ``127.0.0.1:port`` (a context manager).

    The client listens there (``udpin:127.0.0.1:PORT``); the simulator takes
    commands on the port it sends from. Output goes to ``log_path`` (or is
    discarded).
    """

    def __init__(
        self,
        port: int,
        mission: str = "e2",
        seed: int = 0,
        lockstep: bool = True,
        autopilot: str = "px4",
        airborne: bool = False,
        log_path: str | os.PathLike[str] | None = None,
        extra_args: tuple[str, ...] = (),
    ) -> None:
        self.port = port
        self.args = simulator_command(
            port,
            "--mission",
            mission,
            "--seed",
            str(seed),
            "--lockstep" if lockstep else "--realtime",
            "--autopilot",
            autopilot,
            *(["--airborne"] if airborne else []),
            *extra_args,
        )
        self.log_path = Path(log_path) if log_path is not None else None
        self.proc: subprocess.Popen | None = None

    @property
    def client_endpoint(self) -> str:
        """The endpoint string a client listens on."""
        return f"udpin:127.0.0.1:{self.port}"

    def start(self) -> SimProcess:
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            out = open(self.log_path, "wb")
        else:
            out = subprocess.DEVNULL
        try:
            self.proc = start_simulator(self.args, out)
        finally:
            if out is not subprocess.DEVNULL:
                out.close()
        return self

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def pid(self) -> int | None:
        """The child's process id once started."""
        return self.proc.pid if self.proc is not None else None

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout_s``; returns the exit code.

        SIGINT and SIGTERM to this process wait until the child is gone, so a second
        Ctrl-C cannot leave it running.
        """
        proc = self.proc
        if proc is None:
            return None
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        try:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout_s)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        return proc.returncode

    def __enter__(self) -> SimProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
