"""The spectral reference, rendered in a process of its own.

Mitsuba's variant is global to a process, and the Python plugins (reference.bsdfs,
reference.emitters, the integrator) are classes of the variant that was set when they
were defined. So a process that renders RGB (the local model's comparisons, every
RGB-only scene) never switches: a spectral render goes to one worker process started
with `LIGHTGAP_VARIANT` = the spectral counterpart of the variant here
(`scenes.runtime.spectral_variant`: llvm_ad_spectral, cuda_ad_spectral on a GPU), which
imports `reference` there and renders with `reference.render.render` — the same code,
spectral (`reference.spectral_worker`, its own module: this one imports nothing of the
renderer, which calls it). The worker lives as long as this process and keeps its loaded scene, so
repeated renders (halves, rounds) pay its start-up (≈ 2 s) once.

Messages are pickles with a length prefix on the worker's stdin and stdout; the worker's
own stdout goes to stderr (a progress bar, a warning). A `SceneError` (budget refusals
included) or any other error in the worker is raised here as the same type.
"""

from __future__ import annotations

import atexit
import os
import pickle
import struct
import subprocess
import sys
import threading

_lock = threading.Lock()
_worker: subprocess.Popen | None = None


def send_message(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(struct.pack("<Q", len(data)) + data)
    stream.flush()


def recv_message(stream):
    head = stream.read(8)
    if len(head) < 8:
        return None
    (n,) = struct.unpack("<Q", head)
    return pickle.loads(stream.read(n))


def _start() -> subprocess.Popen:
    import scenes.runtime

    env = dict(os.environ, LIGHTGAP_VARIANT=scenes.runtime.spectral_variant())
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen([sys.executable, "-m", "reference.spectral_worker"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, env=env, cwd=os.getcwd())


def stop() -> None:
    """End the worker (it exits when its stdin closes)."""
    global _worker
    w, _worker = _worker, None
    if w is not None and w.poll() is None:
        try:
            w.stdin.close()
            w.wait(timeout=2)  # a render under way is not waited for (Ctrl-C)
        except (OSError, subprocess.TimeoutExpired):
            w.kill()


atexit.register(stop)


def _raise(err: dict):
    """The worker's exception as the same type here (a SceneError keeps file, key, allowed)."""
    import importlib

    try:
        cls = getattr(importlib.import_module(err["module"]), err["name"])
        e = cls.__new__(cls)
        e.__dict__.update(err["attrs"])
        e.args = (err["text"],)
    except Exception:
        e = RuntimeError(f"the spectral reference failed: {err['name']}: {err['text']}")
    raise e from None


def render(scene, **kwargs):
    """`reference.render.render(scene, spectral=True, **kwargs)` in the spectral worker."""
    global _worker
    with _lock:
        if _worker is None or _worker.poll() is not None:
            _worker = _start()
        try:
            send_message(_worker.stdin, (scene, kwargs))
            reply = recv_message(_worker.stdout)
        except (BrokenPipeError, OSError):
            reply = None
        if reply is None:
            code = _worker.poll()
            _worker = None
            raise RuntimeError(f"the spectral reference's worker process ended (exit status {code}); "
                               "its messages are above")
    kind, payload = reply
    if kind == "error":
        _raise(payload)
    return payload
