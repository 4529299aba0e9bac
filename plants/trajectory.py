"""The :class:`Trajectory` record of a rollout and its atomic ``.npz`` + JSON file format.

File format (readable without this package): ``NAME.npz`` holds the arrays below and
``metadata`` (a JSON string); ``NAME.json`` beside it holds the same metadata. Both are
written to a temporary file in the target folder and renamed into place.

Arrays, for ``N`` samples at ``t_k = k dt``: ``time (N,)``, ``state (N, nx)``,
``output (N, ny)`` (measured), ``reference (N, ny)``, ``u_commanded (N, nu)`` (from the
controller), ``u_applied (N, nu)`` (after saturation, held over ``[t_k, t_k + dt)``),
``saturated (N, nu)``, ``disturbance (N, nw)``, ``qpos (N, nq)`` (MuJoCo positions, for
video), ``final_state (nx,)``, one ``stats_<name> (N,)`` per controller statistic, one
``injected_<channel> (N, size)`` per disturbance channel other than the plant's vector
(``observation``, ``action``, ``body_<name>``) and one ``constraint_<name> (N,)`` per
constraint (its excess; ``> 0`` is a violation).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import tempfile
import zipfile
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np

from plantlab.plants.errors import PlantError

_ARRAYS = ("time", "state", "output", "reference", "u_commanded", "u_applied", "saturated",
           "disturbance", "qpos", "final_state")
#: per-sample records beside the arrays, by file prefix: controller statistics, injected
#: disturbances (channel name or ``body_NAME``), constraint excesses
_EXTRAS = {"stats_": "stats", "injected_": "injected", "constraint_": "constraints"}
_UMASK = os.umask(0)
os.umask(_UMASK)
_VERSIONED = ("plantlab", "mujoco", "numpy", "scipy", "pin", "torch", "dm-control", "ruckig")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages a run depends on."""
    versions = {}
    for name in _VERSIONED:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def source_commit() -> str | None:
    """The git commit of plantlab's source (``+dirty`` with uncommitted changes), or
    ``None`` where it is not a git checkout (an installed wheel) or git is missing."""
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                                capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


@dataclasses.dataclass
class Trajectory:
    """Closed-loop simulation record (see the module docstring for shapes)."""

    time: np.ndarray
    state: np.ndarray
    output: np.ndarray
    reference: np.ndarray
    u_commanded: np.ndarray
    u_applied: np.ndarray
    saturated: np.ndarray
    disturbance: np.ndarray
    qpos: np.ndarray
    final_state: np.ndarray
    stats: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    metadata: dict[str, Any] = dataclasses.field(default_factory=dict)
    injected: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    constraints: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    @property
    def dt(self) -> float:
        dt = self.metadata.get("plant", {}).get("dt")
        return float(dt if dt is not None else self.time[1] - self.time[0])

    def __len__(self) -> int:
        return len(self.time)

    def save(self, path: str | Path) -> Path:
        """Write ``path`` (``.npz``) and its ``.json`` metadata atomically; return the path."""
        path = Path(path).with_suffix(".npz")
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        for name, values in arrays.items():
            if values.dtype.kind == "f" and not np.all(np.isfinite(values)):
                raise PlantError(f"trajectory field {name} holds NaN or inf; not saved")
        for prefix, extra in _EXTRAS.items():
            arrays.update({prefix + k: v for k, v in getattr(self, extra).items()})
        return save_arrays(path, arrays, self.metadata)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save`."""
        arrays, meta = load_arrays(path, _ARRAYS, "trajectory")
        extras = {extra: {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
                  for prefix, extra in _EXTRAS.items()}
        return cls(**{name: arrays[name] for name in _ARRAYS}, **extras, metadata=meta)


def save_arrays(path: str | Path, arrays: dict[str, np.ndarray], metadata: dict[str, Any],
                compress: bool = True) -> Path:
    """Write ``path`` (.npz: the arrays plus ``metadata`` as a JSON string) and the same
    metadata as ``.json`` beside it, each atomically; return the .npz path."""
    path = Path(path).with_suffix(".npz")
    text = json.dumps(metadata, indent=2, sort_keys=True, default=_json_default)
    savez = np.savez_compressed if compress else np.savez
    atomic_write(path, lambda f: savez(f, **arrays, metadata=np.array(text)))
    atomic_write(path.with_suffix(".json"), lambda f: f.write(text.encode()))
    return path


def load_arrays(path: str | Path, required: tuple[str, ...], what: str
                ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a file written by :func:`save_arrays`: all arrays and the metadata.

    Raises
    ------
    PlantError
        If there is no such file, it is damaged or truncated, or it is not such a file
        (it lacks one of the ``required`` arrays).
    """
    path = Path(path)
    if not path.is_file():
        raise PlantError(f"no {what} file {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "metadata"}
            meta = json.loads(str(z["metadata"]))
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise PlantError(f"{path} is not a readable plantlab {what} file: {exc}") from exc
    missing = [k for k in required if k not in arrays]
    if missing:
        raise PlantError(f"{path} is not a plantlab {what} file: no {', '.join(missing)}")
    return arrays, meta


def atomic_write(path: Path, write: Any) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    path = Path(path)
    text = json.dumps(obj, indent=2, sort_keys=True, default=_json_default)
    atomic_write(path, lambda f: f.write(text.encode()))
    return path


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
