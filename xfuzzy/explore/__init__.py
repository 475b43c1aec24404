"""``xfuzzy explore``: move the robot in the browser and watch the explanation change, live.

The report (``xfuzzy explain``) is a fixed record of one run; the explorer answers "what if": put the
robot anywhere in the world, turn it, and see what the camera shows, what the CNN reads (next to the
lidar's truth), which rules fire and how strongly, how the steering depends on each distance and how
far a distance would have to move to flip the turn; press play to watch the controller drive from
there (the trajectory ``xfuzzy evaluate`` gives from that start), and scrub back along it.

- :mod:`~xfuzzy.explore.state`: the numbers for a pose (:class:`~xfuzzy.explore.state.Explorer`),
  all from the library's own functions;
- :mod:`~xfuzzy.explore.params`: validation of every request parameter (untrusted input);
- :mod:`~xfuzzy.explore.server`: the HTTP server and its routes;
- ``static/``: the page (``index.html``, ``app.js``, ``style.css``): plain HTML, canvas and JavaScript.

Why the standard library (``http.server``) and no web framework: nothing to install (the project's
dependencies stay what they are, the app starts wherever xfuzzy runs, in a classroom without a
network too), and a small attack surface: a few hundred lines we read ourselves, bound to 127.0.0.1
only, that serve a fixed whitelist of three files and four JSON routes (GET only), check the
``Host`` header, and send a strict Content-Security-Policy. The page shows every string that comes
from the bundle or the world file (names, rule text) through ``textContent``, never as HTML.

This module imports nothing heavy: the CLI's parser imports :func:`serve`'s module lazily.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Any

__all__ = ["serve"]


def serve(
    bundle: str | Path,
    world: str | Path | None = None,
    port: int = 0,
    *,
    threads: int = 1,
    precision: str | None = None,
) -> int:
    """Load a bundle and a world, serve the explorer on 127.0.0.1 until Ctrl-C or SIGTERM; return 0.

    Args:
        bundle: a tsk or hybrid bundle (or a training folder with bundle/).
        world: a world name or file (default: the world the bundle was trained in).
        port: the port (0: any free one; the URL printed says which).
        threads: torch threads (default 1: one-frame CNN passes run fastest on one thread, and the
            second core serves the next request).
        precision: run a hybrid's CNN in this arithmetic ("fp32" or "bf16") instead of its bundle's own
            (``xfuzzy explore --precision``); the line after the URL says so.
    """
    import torch

    from sim2d import load_world
    from xfuzzy.explain.load import load_controller
    from xfuzzy.explore.server import ExploreServer
    from xfuzzy.explore.state import Explorer

    loaded = load_controller(bundle, precision=precision)
    w = load_world(world if world is not None else loaded.trained_world)
    torch.set_num_threads(threads)
    explorer = Explorer(loaded, w)
    server = ExploreServer(explorer, port)  # binds now: a taken port fails before the warm-up
    explorer.warm()

    def stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    # The handler first: a caller that reads the URL line may send SIGTERM at once.
    previous = signal.signal(signal.SIGTERM, stop)
    try:
        print(f"xfuzzy explore: {loaded.label} in '{w.name}' at {server.url}  (Ctrl-C to stop)", flush=True)
        if loaded.precision_note:  # after the URL line, which callers read first
            print(f"note: {loaded.precision_note}", flush=True)
        server.serve_forever()
    except KeyboardInterrupt:
        print("xfuzzy explore: stopped", file=sys.stderr, flush=True)
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.server_close()
    return 0
