"""Import ``mujoco.mjx`` without its probe of the optional Warp backend on the console.

``mujoco.mjx`` tries to import ``warp`` and ``mujoco_warp`` and prints ``Failed to import warp: ...``
on stdout when they are absent (the JAX backend, the one used here, needs neither): a user reads that
as an error. Importing this module first imports ``mujoco.mjx`` with those two lines dropped; any other
output is passed on.
"""

import contextlib
import io

_PROBES = ("Failed to import warp:", "Failed to import mujoco_warp:")

_buf = io.StringIO()
with contextlib.redirect_stdout(_buf):
    import mujoco.mjx  # noqa: F401
for _line in _buf.getvalue().splitlines():
    if not _line.startswith(_PROBES):
        print(_line)
