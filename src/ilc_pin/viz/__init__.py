"""MeshCat views of a learning run (the trials live in a browser, and a self-contained HTML
replay) and matplotlib plots of it. Nothing in the core imports this package.

The views only place geometry; every number they draw comes from the trial records, the robot
models (forward kinematics for link poses) and the reference. meshcat is imported lazily.
Modules: :mod:`.server` (the meshcat-server process, loopback only), :mod:`.connection` (its
ZeroMQ protocol with timeouts), :mod:`.geometry` (a robot's visuals), :mod:`.scene` (what is
drawn where), :mod:`.legend` (the colour key, fixed to the camera), :mod:`.live`
(:class:`LiveViewer`), :mod:`.page` (the offline page: the scene recorded without a server, each
mesh file stored once), :mod:`.replay` (:func:`write_replay_html`), :mod:`.plots` (PNG figures).
Nothing here waits for a browser (no ``vis.wait()``, no ``get_image()``); every request to the
server has a timeout, after which the live view switches itself off and the run goes on.
"""

from .connection import ViewerDisconnected
from .live import LiveViewer
from .replay import write_replay_html
from .scene import POINTS_PER_SEGMENT, ROOT, View, working_area
from .server import MeshcatServer

__all__ = [
    "LiveViewer",
    "MeshcatServer",
    "POINTS_PER_SEGMENT",
    "ROOT",
    "View",
    "ViewerDisconnected",
    "working_area",
    "write_replay_html",
]
