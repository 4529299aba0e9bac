"""MuJoCo's C ``mj_step`` for compiled (numba) inner loops.

A loop that must step the physics between Python-side updates (the pneumatic chambers,
every 1 ms) pays about 1.5 us of Python per ``mujoco.mj_step`` call. Numba calls C
functions through ctypes, so such a loop compiles whole when it calls the C ``mj_step``
of the library the ``mujoco`` package ships (the one its bindings use) on the model's and
data's addresses (``MjModel._address``, ``MjData._address``). Results are bit-identical to
the bindings' ``mujoco.mj_step``.

A MuJoCo fatal error (``mju_error``, e.g. an exhausted arena) inside such a call would
end the process, not raise: the handler the bindings install throws through numba's
frames. The one user, the pneumatic servo, is a single slide joint whose arena MuJoCo
sizes at compile time (an own ``mjcf_path`` of it should stay that small).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco


def _load() -> tuple[ctypes._CFuncPtr | None, str]:
    if not hasattr(mujoco.MjModel, "_address") or not hasattr(mujoco.MjData, "_address"):
        return None, "these MuJoCo bindings do not expose model and data addresses"
    folder = Path(mujoco.__file__).parent
    found = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib")) \
        + sorted(folder.glob("mujoco*.dll"))
    if not found:
        return None, f"no MuJoCo shared library in {folder}"
    try:
        step = ctypes.CDLL(str(found[0])).mj_step
    except (OSError, AttributeError) as exc:
        return None, f"cannot load mj_step from {found[0]}: {exc}"
    step.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    step.restype = None
    return step, f"mj_step from {found[0].name}"


#: ``mj_step(model_address, data_address)`` as a ctypes function, or ``None``
MJ_STEP, MJ_STEP_SOURCE = _load()
