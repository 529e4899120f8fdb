"""Starting a meshcat server on a chosen web port (meshcat 0.3.2 only picks one itself).

``python -m hneuro.viz.server PORT`` runs meshcat's ZMQ/WebSocket bridge on PORT and prints the
``zmq_url=`` and ``web_url=`` lines meshcat's own launcher prints, so the Visualizer can attach.
"""

from __future__ import annotations

import socket
import subprocess
import sys

import meshcat
from meshcat.servers.zmqserver import match_web_url, match_zmq_url


def port_free(port: int, host: str = "127.0.0.1") -> bool:
    """True if a TCP server could listen on ``host:port`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port(host: str = "127.0.0.1") -> int:
    """A port the OS reports free (bind to 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def start_visualizer(port: int | None = None) -> tuple[meshcat.Visualizer, str]:
    """A meshcat Visualizer with its own server subprocess, and a note on the port used.

    ``port=None`` lets meshcat choose (7000 upwards). A busy requested port is replaced by a
    free one, and the note says so."""
    if port is None:
        return meshcat.Visualizer(), ""
    note = ""
    if not port_free(port):
        new = free_port()
        note = f"port {port} is busy; meshcat serves on port {new} instead"
        port = new
    proc = subprocess.Popen([sys.executable, "-u", "-m", "hneuro.viz.server", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        zmq_url = match_zmq_url(proc.stdout.readline().decode().strip())
        match_web_url(proc.stdout.readline().decode().strip())
    except ValueError:
        proc.kill()
        proc.wait()
        raise RuntimeError("meshcat server did not start: "
                           f"{proc.stderr.read().decode()[-500:]}") from None
    vis = meshcat.Visualizer(zmq_url=zmq_url)
    vis.window.server_proc = proc  # so stop_server() ends it like meshcat's own
    return vis, note


def main(argv: list[str] | None = None) -> None:
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    port = int((argv or sys.argv[1:])[0])
    bridge = ZMQWebSocketBridge(port=port)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
