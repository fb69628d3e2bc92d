"""Headless OpenGL backend selection for MuJoCo rendering.

MuJoCo reads ``MUJOCO_GL`` once, when dm_control is first imported, so srl sets a
default before that and turns the backend's obscure failures into actionable errors.
"""

from __future__ import annotations

import importlib
import importlib.util
import os

#: Backends that render without a display, in order of preference.
HEADLESS_BACKENDS = ("egl", "osmesa")
_VALID = ("egl", "osmesa", "glfw")

_HELP = (
    "Set MUJOCO_GL to one of: 'egl' (needs the Debian packages libegl1, libegl-mesa0 and "
    "libgl1-mesa-dri: `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri`), 'osmesa' "
    "(software only: `apt-get install libosmesa6`), or 'glfw' (needs a display, e.g. "
    "Xvfb). `make setup` installs the headless ones. MUJOCO_GL must be set before "
    "dm_control is imported."
)


class RenderingUnavailableError(RuntimeError):
    """Raised when no working OpenGL backend can render the cameras."""


#: Where an unknown ``MUJOCO_GL`` is kept once replaced: in the environment, so that
#: worker processes (spawned with ``MUJOCO_GL=disabled``) refuse it too.
INVALID_BACKEND_VAR = "SRL_INVALID_MUJOCO_GL"


def configure_backend() -> str:
    """Defaults ``MUJOCO_GL`` to ``egl``; call before dm_control is first imported.

    dm_control (and mujoco, which TorchRL imports) refuse to import at all under an
    unknown ``MUJOCO_GL``. So that the error comes where an env is built
    (:func:`check_backend`) and says what to do, an unknown value is remembered (in
    :data:`INVALID_BACKEND_VAR`) and replaced by ``disabled`` for the import. The console
    scripts call this first of all (the console scripts' package imports ``srl.envs`` first).
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    backend = os.environ["MUJOCO_GL"].lower()
    if backend not in _VALID and backend not in ("disable", "disabled", "off", "false", "0"):
        os.environ[INVALID_BACKEND_VAR] = os.environ["MUJOCO_GL"]
        os.environ["MUJOCO_GL"] = backend = "disabled"
    if backend in HEADLESS_BACKENDS:
        # PyOpenGL must agree with MuJoCo about the platform, or EGL contexts fail to load.
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    # With a CUDA build of torch, importing triton after an EGL context exists segfaults
    # (see the dm_control notes); importing it first is harmless where it is installed.
    if importlib.util.find_spec("triton") is not None:
        importlib.import_module("triton")
    return backend


def check_backend() -> None:
    """Raises :class:`RenderingUnavailableError` if ``MUJOCO_GL`` was set to a bad value."""
    invalid = os.environ.get(INVALID_BACKEND_VAR)
    if invalid is not None:
        raise RenderingUnavailableError(
            f"MUJOCO_GL={invalid!r} is not a MuJoCo rendering backend. {_HELP}"
        )


def rendering_error(cause: BaseException) -> RenderingUnavailableError:
    """Wraps a failure of the first render into an error that says what to do."""
    backend = os.environ.get("MUJOCO_GL", "")
    return RenderingUnavailableError(
        f"Rendering the cameras failed with MUJOCO_GL={backend!r} "
        f"({type(cause).__name__}: {cause}). {_HELP} For state-only runs use obs='features', "
        "which never renders."
    )
