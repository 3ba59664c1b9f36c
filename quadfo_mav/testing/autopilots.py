"""Real autopilot SITLs as context managers: PX4 v1.16 SIH and ArduCopter 4.6.2, from the project's shared folder.

::

    with Px4Sih(tmp_path, speed_factor=4) as px4:       # returns once PX4 says "Ready for takeoff"
        run(["quadfo-mav", "--connect", px4.client_url, ...])
    with ArduPilotSitl(tmp_path, speedup=4) as ap:      # returns once the process runs; the EKF is not ready
        ...

Both start the folder's own ``run`` script with a work directory of their own (the shared folder stays
read-only), in a new session, and stop it with SIGTERM (then SIGKILL after ``stop_timeout_s``). The ports are
fixed by the SITLs, so only one instance of each may run on a host (or in a network namespace): ``start``
refuses with :class:`AutopilotUnavailable` when one of them is taken.

The shared folder is ``$QUADFO_SHARED`` or ``../shared`` beside the repository (as CI lays it out).
:func:`unavailable` says why a SITL cannot be started here (folder absent, binary not executable), for a
test's skip reason.

PX4's posix build runs its shell commands (``px4-param``, ``px4-commander``, ...) as symlinks to the ``px4``
binary. A copy of the folder that flattened those symlinks into small text files (as ours is) leaves them
non-executable, and the start script fails at its first ``param`` call. :class:`Px4Sih` therefore puts a
directory of real symlinks after the folder's ``bin`` on ``PATH``: the shell passes over a non-executable
match and takes ours.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path
from typing import Mapping, Optional

REPO = Path(__file__).resolve().parents[2]


class AutopilotUnavailable(RuntimeError):
    """The SITL cannot run here (folder absent, ports taken, did not become ready)."""


def shared_dir() -> Path:
    return Path(os.environ.get("QUADFO_SHARED", REPO.parent / "shared"))


def _port_free(port: int, kind: int) -> bool:
    s = socket.socket(socket.AF_INET, kind)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def can_realtime(priority: int = 10) -> bool:
    """Whether this process may run threads under SCHED_FIFO (Linux with CAP_SYS_NICE)."""
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_FIFO"):
        return False
    old_policy, old_param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        return False
    os.sched_setscheduler(0, old_policy, old_param)
    return True


_PRIVATE_TMP = r"""set -e
old=/run/quadfo-px4-tmp.$$
mkdir -p "$old"
mount --bind /tmp "$old"
mount -t tmpfs -o mode=1777 tmpfs /tmp
while [ "$1" != "--" ]; do
  case "$1" in /tmp/*) mkdir -p "$1"; mount --bind "$old${1#/tmp}" "$1";; esac
  shift
done
shift
umount -l "$old"; rmdir "$old"
exec "$@"
"""
"""Run the command with a fresh /tmp, carrying over the paths given before ``--`` that lie under /tmp (the work
directory's parent, and the shared folder, which CI may lay out under /tmp)."""
_private_tmp: Optional[bool] = None


def private_tmp_available() -> bool:
    """Whether a SITL can be given a private /tmp (root, and ``unshare --mount`` works here)."""
    global _private_tmp
    if _private_tmp is None:
        try:
            _private_tmp = os.geteuid() == 0 and subprocess.run(
                ["unshare", "--mount", "--propagation", "private", "true"], capture_output=True,
                timeout=10).returncode == 0
        except (OSError, subprocess.SubprocessError):
            _private_tmp = False
    return _private_tmp


class _Sitl:
    """One SITL process started from ``shared/<folder>/run WORKDIR``."""

    folder = ""
    binary = ""
    log_name = ""
    udp_ports: tuple[int, ...] = ()
    tcp_ports: tuple[int, ...] = ()
    client_url = "udpin:127.0.0.1:14540"
    """Where the autopilot's companion link sends (both SITLs send to 127.0.0.1:14540)."""

    def __init__(self, workdir: Path | str, *, env: Optional[Mapping[str, str]] = None,
                 ready_timeout_s: float = 60.0, stop_timeout_s: float = 10.0, realtime_priority: int = 0) -> None:
        self.workdir = Path(workdir)
        self.realtime_priority = realtime_priority
        """SCHED_FIFO priority of the SITL's process (0: the normal scheduler), as a flight computer runs it;
        needs CAP_SYS_NICE (:func:`can_realtime`)."""
        self.extra_env = dict(env or {})
        self.ready_timeout_s = ready_timeout_s
        self.stop_timeout_s = stop_timeout_s
        self.proc: Optional[subprocess.Popen] = None

    @classmethod
    def home(cls) -> Path:
        return shared_dir() / cls.folder

    @classmethod
    def unavailable(cls) -> Optional[str]:
        """Why this SITL cannot be started here, or None."""
        home = cls.home()
        if not (home / "run").is_file():
            return f"{home}/run is absent (the project's shared folder is not beside the repository)"
        if not os.access(home / "bin" / cls.binary, os.X_OK):
            return f"{home}/bin/{cls.binary} is not executable"
        return None

    @property
    def log_path(self) -> Path:
        return self.workdir / self.log_name

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def _environment(self) -> dict[str, str]:
        env = dict(os.environ)
        env.update(self.extra_env)
        return env

    def _wait_ready(self) -> None:
        """Return when the SITL can be flown; raise AutopilotUnavailable otherwise."""

    def _command(self) -> list[str]:
        return [str(self.home() / "run"), str(self.workdir)]

    def start(self) -> "_Sitl":
        why = self.unavailable()
        if why:
            raise AutopilotUnavailable(why)
        taken = [f"UDP {p}" for p in self.udp_ports if not _port_free(p, socket.SOCK_DGRAM)]
        taken += [f"TCP {p}" for p in self.tcp_ports if not _port_free(p, socket.SOCK_STREAM)]
        if taken:
            raise AutopilotUnavailable(f"{self.folder}: port(s) {', '.join(taken)} in use "
                                       "(another instance running?)")
        self.workdir.mkdir(parents=True, exist_ok=True)
        rt = self.realtime_priority
        preexec = (lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt))) if rt else None
        self.proc = subprocess.Popen(self._command(), env=self._environment(),
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, start_new_session=True, preexec_fn=preexec)
        try:
            self._wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self) -> Optional[int]:
        """SIGTERM the process group, SIGKILL after ``stop_timeout_s``; the exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            for sig, wait_s in ((signal.SIGTERM, self.stop_timeout_s), (signal.SIGKILL, 5.0)):
                try:
                    os.killpg(self.proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self.proc.wait(wait_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        return self.proc.returncode

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class Px4Sih(_Sitl):
    """PX4 v1.16 SITL with the SIH quadrotor (``shared/px4-sih``); ready at "Ready for takeoff"."""

    folder = "px4-sih"
    binary = "px4"
    log_name = "px4.log"
    udp_ports = (14580, 18570, 19450)
    truth_url = "udpin:127.0.0.1:19410"
    """Where SIH sends HIL_STATE_QUATERNION (ground truth)."""

    def __init__(self, workdir: Path | str, *, speed_factor: float = 1.0, **kw) -> None:
        super().__init__(workdir, **kw)
        self.speed_factor = speed_factor

    def _command_links(self) -> Path:
        """A directory of ``px4-<command>`` symlinks to the binary, beside (not inside) the wiped work dir."""
        links = self.workdir.parent / f"{self.workdir.name}.px4-commands"
        links.mkdir(parents=True, exist_ok=True)
        real = self.home() / "bin" / "px4"
        for entry in (self.home() / "bin").iterdir():
            if entry.name.startswith("px4-") and entry.suffix != ".sh":
                link = links / entry.name
                if not link.is_symlink():
                    link.symlink_to(real)
        return links

    def _command(self) -> list[str]:
        """PX4's posix build keeps its server socket and lock at fixed paths (``/tmp/px4-sock-0``,
        ``/tmp/px4_lock-0``), so a second PX4 on the host refuses to start ("PX4 server already running") even
        in another network namespace. Where we may (root, ``unshare``), PX4 gets a /tmp of its own in a private
        mount namespace, with only the work directory's parent (work dir and command links) and the shared
        folder carried over."""
        cmd = super()._command()
        if not private_tmp_available():
            return cmd
        return ["unshare", "--mount", "--propagation", "private", "sh", "-c", _PRIVATE_TMP, "sh",
                str(self.workdir.resolve().parent), os.path.abspath(self.home()), "--", *cmd]

    def _environment(self) -> dict[str, str]:
        env = super()._environment()
        env["PATH"] = env.get("PATH", "") + os.pathsep + str(self._command_links())
        env["PX4_SIM_SPEED_FACTOR"] = f"{self.speed_factor:g}"
        return env

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.ready_timeout_s
        while time.monotonic() < deadline:
            if "Ready for takeoff" in self.log_text():
                return
            if not self.alive():
                raise AutopilotUnavailable(f"PX4 exited with {self.proc.returncode} before it was ready; "
                                           f"{self.log_path}:\n{self.log_text()[-2000:]}")
            time.sleep(0.1)
        raise AutopilotUnavailable(f"PX4 not ready after {self.ready_timeout_s:g} s; "
                                   f"{self.log_path}:\n{self.log_text()[-2000:]}")


class ArduPilotSitl(_Sitl):
    """ArduCopter 4.6.2 SITL (``shared/ardupilot-sitl``); returned as soon as the process runs (cold start:
    its EKF finds a position about 40 s of simulated time later, which the client must wait for)."""

    folder = "ardupilot-sitl"
    binary = "arducopter"
    log_name = "copter.log"
    tcp_ports = (5760,)

    def __init__(self, workdir: Path | str, *, speedup: float = 1.0, **kw) -> None:
        super().__init__(workdir, **kw)
        self.speedup = speedup

    def _environment(self) -> dict[str, str]:
        env = super()._environment()
        env["ARDUPILOT_SPEEDUP"] = f"{self.speedup:g}"
        return env

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + min(self.ready_timeout_s, 10.0)
        while time.monotonic() < deadline:
            if not self.alive():
                raise AutopilotUnavailable(f"ArduCopter exited with {self.proc.returncode}; "
                                           f"{self.log_path}:\n{self.log_text()[-2000:]}")
            if self.log_path.exists() and not _port_free(5760, socket.SOCK_STREAM):
                return
            time.sleep(0.1)
        raise AutopilotUnavailable(f"ArduCopter did not open TCP 5760 in time; {self.log_path}:\n"
                                   f"{self.log_text()[-2000:]}")
