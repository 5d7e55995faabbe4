"""The spectral reference's worker process (`python -m reference.spectral_worker`,
started by `reference.spectral` with the spectral variant in `LIGHTGAP_VARIANT`):
it renders each (scene, kwargs) that arrives on stdin with `reference.render.render`
and replies on stdout with the Frame or the error (type, attributes, text).
"""

from __future__ import annotations

import os
import pickle
import sys
import traceback

import scenes.runtime

from .spectral import recv_message, send_message


def serve() -> None:
    """The worker: render each (scene, kwargs) that arrives, reply with the Frame or the error."""
    out = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # prints and bars go to stderr
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it closes our stdin, we end
    inp = sys.stdin.buffer
    scenes.runtime.mitsuba()
    import reference  # noqa: F401  (the plugins, registered for the spectral variant)
    from reference.render import render as render_reference

    while True:
        msg = recv_message(inp)
        if msg is None:
            return
        scene, kwargs = msg
        try:
            reply = ("frame", render_reference(scene, spectral=True, **kwargs))
        except Exception as e:
            attrs = {k: v for k, v in getattr(e, "__dict__", {}).items()}
            try:
                pickle.dumps(attrs)
            except Exception:
                attrs = {}
            if not isinstance(e, ValueError):  # a SceneError is its own message; others get where
                traceback.print_exc()
            reply = ("error", {"module": type(e).__module__, "name": type(e).__qualname__, "attrs": attrs,
                               "text": str(e)})
        send_message(out, reply)


if __name__ == "__main__":
    serve()
