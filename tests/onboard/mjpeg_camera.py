"""A stand-in USB/IP camera for the tests, run as its own process: an MJPEG-over-HTTP
stream of side-by-side stereo frames (a wall sliding 1 px per frame, 12 px disparity) at
20 Hz. ``python mjpeg_camera.py PORTFILE UP DOWN UP``: from the first client on it streams
for UP seconds, answers 503 for DOWN seconds (unplugged), streams UP seconds more, exits."""

import sys
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.datasets.synthetic import inspection_scene

W, H = 320, 240


def main(port_file: Path, up: float, down: float, up_again: float) -> None:
    scene = inspection_scene(H, W + 400, seed=3)
    state = {"start": None, "sent": 0}

    def phase() -> str:
        if state["start"] is None:
            state["start"] = time.monotonic()
        t = time.monotonic() - state["start"]
        if t < up:
            return "up"
        if t < up + down:
            return "down"
        return "up" if t < up + down + up_again else "over"

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            if phase() != "up":
                self.send_error(503)
                return
            self.send_response(200)
            self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=f")
            self.end_headers()
            try:
                while phase() == "up":
                    i = state["sent"] % 300
                    pair = np.hstack([scene[:, 28 + i : 28 + i + W], scene[:, 40 + i : 40 + i + W]])
                    jpeg = cv2.imencode(".jpg", pair)[1].tobytes()
                    head = f"--f\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
                    self.wfile.write(head.encode() + jpeg + b"\r\n")
                    state["sent"] += 1
                    time.sleep(0.05)
            except (BrokenPipeError, ConnectionResetError):
                return

        def log_message(self, *args) -> None:
            return

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    server.daemon_threads = True
    server.timeout = 0.05
    port_file.write_text(str(server.server_address[1]))
    while phase() != "over" or state["start"] is None:
        server.handle_request()
    server.server_close()


if __name__ == "__main__":
    main(Path(sys.argv[1]), *(float(v) for v in sys.argv[2:5]))
