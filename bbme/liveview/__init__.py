"""A live view in the browser: the annotated video, the Fig. 3 panels on demand, and the current
decision, obstacles and fps, for a robot without a display (``bbme detect SOURCE --serve``).

Standard-library HTTP server in a thread; a plain HTML page with a few lines
of JavaScript; no build step. The server keeps only the newest frame, so the
detector never waits for a browser.
"""

from .address import DEFAULT_ADDRESS, is_loopback, parse_address
from .server import LiveView, start_live_view
from .state import LatestFrame

__all__ = ["LiveView", "LatestFrame", "start_live_view", "parse_address", "is_loopback", "DEFAULT_ADDRESS"]
