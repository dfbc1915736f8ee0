"""The live meshcat viewer listens on loopback only (issue 12): every listening TCP socket of
its server process, read from /proc (no psutil), is bound to 127.0.0.1 and none to IPv6."""

from __future__ import annotations

import importlib.util
import os
import select
import subprocess
import sys
from pathlib import Path

import pytest

# meshcat is not imported here (its import raises the recursion limit to 3000 process-wide)
pytestmark = [
    pytest.mark.skipif(importlib.util.find_spec("meshcat") is None, reason="needs meshcat"),
    pytest.mark.skipif(not Path("/proc/self/net/tcp").exists(),
                       reason="needs Linux /proc/<pid>/net/tcp"),
]

LISTEN = "0A"  # TCP state code in /proc/net/tcp (include/net/tcp_states.h: TCP_LISTEN = 10)


def _socket_inodes(pid: int) -> set[str]:
    out = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(target[len("socket:["):-1])
    return out


def _address(hex_addr: str) -> str:
    """/proc/net/tcp{,6} local address ("0100007F:1770") as "127.0.0.1:6000" or "[::]:7000"."""
    host, port = hex_addr.split(":")
    if len(host) == 8:  # IPv4, little-endian bytes
        ip = ".".join(str(int(host[i:i + 2], 16)) for i in (6, 4, 2, 0))
    else:  # IPv6: four little-endian 32-bit words
        words = [host[i:i + 8] for i in range(0, 32, 8)]
        raw = b"".join(bytes.fromhex(w)[::-1] for w in words)
        ip = "[" + ":".join(raw[i:i + 2].hex() for i in range(0, 16, 2)) + "]"
    return f"{ip}:{int(port, 16)}"


def listening(pid: int) -> list[tuple[str, str]]:
    """(table, local address) of every listening TCP socket the process holds."""
    inodes = _socket_inodes(pid)
    found = []
    for table in ("tcp", "tcp6"):
        lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        for line in lines:
            cols = line.split()
            if cols[3] == LISTEN and cols[9] in inodes:
                found.append((table, _address(cols[1])))
    return found


def test_address_decoding_reference_values():
    # /proc/net/tcp prints the IPv4 address as a little-endian hex word
    assert _address("0100007F:1770") == "127.0.0.1:6000"
    assert _address("00000000:1B58") == "0.0.0.0:7000"
    assert _address("00000000000000000000000000000000:1B58").endswith("]:7000")


def test_meshcat_viewer_listens_on_loopback_only():
    from viz.viewer import MeshcatViewer

    with MeshcatViewer(timeout=30.0) as v:
        socks = listening(v.pid)
        assert v.web_url.startswith("http://127.0.0.1:") and v.zmq_url.startswith("tcp://127.0.0.1:")
        web_port = int(v.web_url.split(":")[2].split("/")[0])
        zmq_port = int(v.zmq_url.rsplit(":", 1)[1])
    assert sorted(socks) == sorted([("tcp", f"127.0.0.1:{web_port}"),
                                    ("tcp", f"127.0.0.1:{zmq_port}")]), socks


def test_meshcat_own_server_would_listen_everywhere():
    """The reference behaviour the viewer works around: meshcat's bare server module puts its
    web server on all interfaces (this is what `view` did before)."""
    proc = subprocess.Popen([sys.executable, "-u", "-m", "meshcat.servers.zmqserver"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, bufsize=0,
                            start_new_session=True)
    try:
        out = b""
        while out.count(b"\n") < 2:  # zmq_url=..., web_url=...
            ready, _, _ = select.select([proc.stdout], [], [], 30.0)
            assert ready, f"meshcat server printed no URLs within 30 s: {out!r}"
            chunk = os.read(proc.stdout.fileno(), 4096)
            assert chunk, f"meshcat server exited: {out!r}"
            out += chunk
        assert b"web_url=http://127.0.0.1:" in out, out
        socks = listening(proc.pid)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    print(socks)  # measured here: ('tcp', '0.0.0.0:7000'), ('tcp', '127.0.0.1:6000'), ('tcp6', '[::]:7000')
    addrs = [a for _, a in socks]
    assert any(a.startswith("0.0.0.0:") or a.startswith("[0000:") for a in addrs), socks
