"""Import ``mujoco.mjx`` without the ``Failed to import warp: ...`` lines its probe of the optional Warp
backend prints on stdout (the JAX backend used here needs none; a user reads them as errors)."""

import contextlib
import io

_PROBES = ("Failed to import warp:", "Failed to import mujoco_warp:")

_buf = io.StringIO()
with contextlib.redirect_stdout(_buf):
    import mujoco.mjx  # noqa: F401
for _line in _buf.getvalue().splitlines():
    if not _line.startswith(_PROBES):
        print(_line)
