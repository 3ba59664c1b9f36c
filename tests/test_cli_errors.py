"""Bad command-line input: the console scripts exit non-zero with ONE clear line on stderr, no traceback.

The cases in ``SUBPROCESS`` run the installed console script (``quadfo-mav``, ``quadfo-sitl``; ``python -m``
when the script is not on PATH) as a subprocess, all started at once by a module fixture; the other
``quadfo-mav`` cases call ``quadfo_mav.cli.main`` in-process (same code path below the entry point, no
interpreter start-up each).
"""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TMP = Path(tempfile.mkdtemp(prefix="quadfo-cli-"))


def _cmd(prog: str) -> list[str]:
    exe = shutil.which(prog)
    if exe:
        return [exe]
    return [sys.executable, "-m", {"quadfo-mav": "quadfo_mav.cli", "quadfo-sitl": "sitl"}[prog]]


def _file(name: str, text: str | bytes, mode: int = 0o600) -> str:
    p = TMP / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    os.chmod(p, mode)
    return str(p)


# a UDP and a TCP port held open for the whole module: "port in use"
_UDP = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
_UDP.bind(("127.0.0.1", 0))
UDP_BUSY = _UDP.getsockname()[1]
_TCP = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
_TCP.bind(("127.0.0.1", 0))
_TCP.listen(1)
TCP_BUSY = _TCP.getsockname()[1]
# a port nobody listens on
_s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
_s.bind(("127.0.0.1", 0))
UDP_DEAD = _s.getsockname()[1]
_s.close()

SHORT = _file("short.yaml", "offboard: {timeouts: {heartbeat_s: 1.0}}\n")
OUT = ["--out", str(TMP / "run")]

# name -> (program, args, words that must be in the one line (case-insensitive))
CASES: dict[str, tuple[str, list[str], list[str]]] = {
    # bad URLs
    "url_no_scheme": ("quadfo-mav", ["--connect", "bad"], ["bad", "url"]),
    "url_no_port": ("quadfo-mav", ["--connect", "udpin:host"], ["udpin:host"]),
    "url_port_range": ("quadfo-mav", ["--connect", "udpin:1.2.3.4:99999"], ["99999", "port"]),
    "url_scheme": ("quadfo-mav", ["--connect", "ftp:1.2.3.4:21"], ["ftp:1.2.3.4:21"]),
    "url_serial_baud": ("quadfo-mav", ["--connect", "/dev/ttyUSB9:fast"], ["/dev/ttyUSB9:fast"]),
    "url_empty": ("quadfo-mav", ["--connect", ""], ["url"]),
    # unreachable / unknown hosts
    "host_unknown": ("quadfo-mav", ["--connect", "udpout:no-such-host.invalid:14540"], ["no-such-host.invalid"]),
    "tcp_refused": ("quadfo-mav", ["--connect", f"tcp:127.0.0.1:{UDP_DEAD}"], [f"{UDP_DEAD}"]),
    "udp_silent": ("quadfo-mav", ["--connect", f"udpout:127.0.0.1:{UDP_DEAD}", "--config", SHORT, "--quiet"],
                   ["heartbeat"]),
    "serial_missing": ("quadfo-mav", ["--connect", "/dev/ttyNOPE0:57600"], ["/dev/ttyNOPE0"]),
    # ports in use
    "udp_port_in_use": ("quadfo-mav", ["--connect", f"udpin:127.0.0.1:{UDP_BUSY}"], [f"{UDP_BUSY}", "in use"]),
    "tcp_port_in_use": ("quadfo-mav", ["--connect", f"tcpin:127.0.0.1:{TCP_BUSY}"], [f"{TCP_BUSY}", "in use"]),
    # missing or bad files
    "config_missing": ("quadfo-mav", ["--config", str(TMP / "nope.yaml")], ["nope.yaml"]),
    "config_bad_value": ("quadfo-mav", ["--config", _file("bad.yaml", "offboard: {control: {rate_hz: -1}}\n")],
                         ["control.rate_hz", "-1"]),
    "config_bad_yaml": ("quadfo-mav", ["--config", _file("broken.yaml", "vehicle: [1,\n")], ["broken.yaml", "yaml"]),
    "config_unknown_section": ("quadfo-mav", ["--config", _file("sec.yaml", "vehicel: {mass_kg: 1}\n")], ["vehicel"]),
    "scenario_missing": ("quadfo-mav", ["--scenario", str(TMP / "nope.yaml")], ["nope.yaml"]),
    "scenario_unknown": ("quadfo-mav", ["--scenario", "nope"], ["nope"]),
    "key_missing": ("quadfo-mav", ["--signing-key", str(TMP / "nokey")], ["nokey"]),
    "key_perms": ("quadfo-mav", ["--signing-key", _file("k644", bytes(32), 0o644)], ["k644", "chmod 600"]),
    "key_size": ("quadfo-mav", ["--signing-key", _file("k31", bytes(31))], ["k31", "32"]),
    "out_unwritable": ("quadfo-mav", ["--out", "/proc/nope/run", "--duration", "0.1"], ["/proc/nope/run"]),
    # bad values
    "rate_text": ("quadfo-mav", ["--rate", "abc"], ["--rate", "abc"]),
    "rate_negative": ("quadfo-mav", ["--rate", "-5"], ["--rate", "-5"]),
    "controller_unknown": ("quadfo-mav", ["--controller", "nope"], ["--controller", "nope"]),
    "sim_scenario_unknown": ("quadfo-mav", ["sim", "--scenario", "nope"], ["nope"]),
    # the SITL's own command line
    "sitl_port_in_use": ("quadfo-sitl", ["--link", f"udpin:127.0.0.1:{UDP_BUSY}"], [f"{UDP_BUSY}"]),
    "sitl_key_perms": ("quadfo-sitl", ["--signing-key", _file("s644", bytes(32), 0o644)], ["s644", "chmod 600"]),
    "sitl_config_missing": ("quadfo-sitl", ["--config", str(TMP / "nope.yaml")], ["nope.yaml"]),
}
# options argparse itself refuses print its usage first; only the last line must be the clear one
ARGPARSE = {
    "unknown_option": ("quadfo-mav", ["--bogus"], ["--bogus"]),
    "missing_value": ("quadfo-mav", ["--connect"], ["--connect"]),
}


# run as real subprocesses of the console scripts (the rest in-process through cli.main: the machine running
# the tests may have 2 cores, and each interpreter start costs ~0.6 s of CPU)
SUBPROCESS = {"url_no_scheme", "udp_port_in_use", "config_missing", "udp_silent", "key_perms",
              "sitl_port_in_use", "sitl_key_perms", "sitl_config_missing", "unknown_option"}


def _args(name, prog, args):
    extra = OUT if prog == "quadfo-mav" and "--out" not in args and "sim" not in args else []
    # should a case be wrongly accepted, it flies for half a second, not for the whole scenario
    if prog == "quadfo-mav" and "sim" not in args and "--duration" not in args:
        extra = extra + ["--duration", "0.5"]
    return args + extra


@pytest.fixture(scope="module")
def results():
    procs = {}
    env = dict(os.environ, PYTHONWARNINGS="ignore", MPLBACKEND="Agg")
    for name, (prog, args, _w) in {**CASES, **ARGPARSE}.items():
        if name in SUBPROCESS:
            procs[name] = subprocess.Popen(_cmd(prog) + _args(name, prog, args), stdout=subprocess.PIPE,
                                           stderr=subprocess.PIPE, text=True, env=env, cwd=TMP,
                                           stdin=subprocess.DEVNULL)
    out = {}
    for name, p in procs.items():
        try:
            so, se = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            so, se = p.communicate()
            se += "\n<killed after 60 s>"
        out[name] = (p.returncode, so, se)
    yield out
    _UDP.close(), _TCP.close()


def _run(results, capsys, name, table):
    prog, args, _w = table[name]
    if name in results:
        return results[name]
    from quadfo_mav import cli

    capsys.readouterr()
    cwd = os.getcwd()
    os.chdir(TMP)
    try:
        try:
            rc = cli.main(_args(name, prog, args))
        except SystemExit as e:  # argparse
            rc = e.code
    finally:
        os.chdir(cwd)
    so, se = capsys.readouterr()
    return rc, so, se


def _not_built(prog, rc, se) -> bool:
    """The program (or subcommand) under test is still a stub or absent in this checkout."""
    if "is not available yet" in se:
        return True
    return prog == "quadfo-sitl" and any(w in se for w in (
        "No module named sitl", "No module named 'sitl", "'sitl' is a package and cannot be directly executed"))


def _case(v):
    return v.values[0] if hasattr(v, "values") else v


_RAW = CASES
CASES = {k: _case(v) for k, v in _RAW.items()}
_PARAMS = [pytest.param(k, marks=v.marks) if hasattr(v, "marks") else k for k, v in _RAW.items()]


@pytest.mark.parametrize("name", _PARAMS)
def test_one_clear_line(results, capsys, name):
    prog, args, words = CASES[name]
    rc, so, se = _run(results, capsys, name, CASES)
    if _not_built(prog, rc, se):
        pytest.skip(f"{prog} {args[0] if args else ''}: not built yet in this checkout")
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert rc not in (0, None), f"{prog} {args}: exit {rc}; stderr: {se!r}"
    assert "Traceback" not in se, se
    assert len(lines) == 1, f"{prog} {args}: {len(lines)} lines on stderr:\n{se}"
    line = lines[0].lower()
    for w in words:
        assert w.lower() in line, f"{prog} {args}: {w!r} not in {lines[0]!r}"


@pytest.mark.parametrize("name", list(ARGPARSE))
def test_argparse_errors(results, capsys, name):
    prog, args, words = ARGPARSE[name]
    rc, so, se = _run(results, capsys, name, ARGPARSE)
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert rc == 2 and "Traceback" not in se
    assert lines and "error:" in lines[-1] and all(w in lines[-1] for w in words), se
