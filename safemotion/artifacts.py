"""Plans and Logs: the versioned artifacts that the planner and the controller write.

A :class:`Plan` is the offline planner's output: a joint trajectory sampled at knots with
positions, velocities, accelerations and torques. A :class:`Log` is what the 1 kHz MuJoCo
controller records: the measured joint series, per point-of-interest (POI) safety
quantities, and diagnostics.

File format (``format_version`` 1)
----------------------------------
One ``.npz`` file (a zip of ``.npy`` arrays, readable with plain :func:`numpy.load`,
no pickling). Besides the data arrays it holds a JSON header stored as a 0-d unicode
array under the key ``__meta__``::

    {
      "format": "safemotion.plan" | "safemotion.log",
      "format_version": 1,
      "joint_names": [...],
      "segments": [{"name": "A->B", "start": "A", "end": "B", "t0": 0.0, "t1": 1.2}, ...],
      "meta": {...free metadata...},
      # Plan only:  "interpolation": "piecewise_constant_acceleration" | "linear"
      # Log only:   "poi": [{"name": ..., "keys": ["v", "m_u", "v_safe", ...]}, ...],
      #             "qp_status_names": {"0": "solved", ...}, "events": [...]
    }

Arrays: Plan ``t q qd qdd tau``; Log ``t q qd tau`` and optionally ``rcm_error``,
``controller_step_us``, ``qp_status`` and ``poi.<i>.<key>`` (``i`` indexes ``"poi"``).

The loader refuses an unknown ``format``, a ``format_version`` it does not know, a file of
the other kind (a Log given to :meth:`Plan.load`) and files missing required arrays, each
with an :class:`~safemotion.exceptions.ArtifactError` naming the file. Files are written
atomically (:func:`safemotion.io.atomic_path`); ``.npz`` is appended to a path that does not
already end in it.

Free metadata
-------------
``meta`` is any JSON-compatible dict. It is normalised to its JSON form when the object is
built (tuples become lists, numpy scalars Python numbers, numpy arrays lists, dict keys
strings), so what you see is exactly what a save/load round trip gives back.
:func:`standard_meta` fills the conventional keys:

=====================  =====================================================
``scenario``           scenario name
``scenario_file``      path of the scenario file
``scenario_sha256``    sha256 hex digest of the scenario file's bytes (``Scenario.hash``:
                       with a URDF robot, of the file's and the URDF's digests)
``created_utc``        creation time, UTC ISO-8601 (``2025-01-31T12:00:00+00:00``)
``software_versions``  ``{"python": ..., "safemotion": ..., "numpy": ..., ...}``
``controller``         controller name (Logs)
``solver_stats``       solver statistics (Plans), e.g. iterations, wall time [s]
=====================  =====================================================

Units: time [s]; joint positions [rad] (revolute) or [m] (prismatic), velocities
[rad/s | m/s], accelerations [rad/s² | m/s²], torques [N m] or forces [N].
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import platform
import re
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from safemotion.exceptions import ArtifactError, unknown_choice
from safemotion.io import MAX_FILE_BYTES, atomic_path, regular_file

__all__ = [
    "FORMAT_VERSION",
    "INTERPOLATIONS",
    "LOG_FORMAT",
    "PLAN_FORMAT",
    "SUPPORTED_VERSIONS",
    "Log",
    "Plan",
    "Segment",
    "load_artifact",
    "read_header",
    "sha256_file",
    "software_versions",
    "standard_meta",
    "utc_timestamp",
]

FORMAT_VERSION: int = 1
"""The format version this module writes."""

SUPPORTED_VERSIONS: tuple[int, ...] = (1,)
"""The format versions this module can read."""

PLAN_FORMAT = "safemotion.plan"
LOG_FORMAT = "safemotion.log"
_FORMATS = (PLAN_FORMAT, LOG_FORMAT)

INTERPOLATIONS: tuple[str, ...] = ("piecewise_constant_acceleration", "linear")
"""Valid values of :attr:`Plan.interpolation`."""

_META_KEY = "__meta__"
_EXT = ".npz"
_POI_REQUIRED = ("v", "m_u", "v_safe")
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_DEFAULT_PACKAGES = (
    "safemotion",
    "numpy",
    "scipy",
    "casadi",
    "pin",
    "proxsuite",
    "qpsolvers",
    "toppra",
    "mujoco",
    "pydantic",
)

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------------------
# Metadata helpers
# --------------------------------------------------------------------------------------


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Return the sha256 hex digest of a file's bytes (e.g. a scenario file).

    Args:
        path: File to hash.

    Returns:
        64-character lowercase hex digest.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def utc_timestamp() -> str:
    """Return the current time as UTC ISO-8601 with seconds, e.g. ``2025-01-31T12:00:00+00:00``."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def software_versions(packages: Sequence[str] = _DEFAULT_PACKAGES) -> dict[str, str]:
    """Return the installed versions of ``packages`` plus ``python``.

    Packages that are not installed are left out.

    Args:
        packages: Distribution names to look up.

    Returns:
        Mapping distribution name -> version string.
    """
    versions = {"python": platform.python_version()}
    for name in packages:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            continue
    return versions


def standard_meta(
    *,
    scenario: str | None = None,
    scenario_path: str | os.PathLike[str] | None = None,
    controller: str | None = None,
    solver_stats: Mapping[str, Any] | None = None,
    scenario_sha256: str | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """Build free metadata with the conventional keys (see the module docstring).

    ``created_utc`` and ``software_versions`` are always filled; the other keys only when
    given. ``extra`` entries are added last and may override any key.

    Args:
        scenario: Scenario name.
        scenario_path: Scenario file; its path and the sha256 of its bytes are recorded.
        controller: Controller name.
        solver_stats: Solver statistics (iterations, wall time [s], status, ...).
        scenario_sha256: The scenario's hash (``Scenario.hash``), recorded in place of the
            file's digest when given: for a robot built from a URDF it covers the URDF too.
        **extra: Further JSON-compatible entries.

    Returns:
        A new metadata dict.
    """
    meta: dict[str, Any] = {}
    if scenario is not None:
        meta["scenario"] = scenario
    if scenario_path is not None:
        meta["scenario_file"] = str(scenario_path)
        meta["scenario_sha256"] = scenario_sha256 or sha256_file(scenario_path)
    if controller is not None:
        meta["controller"] = controller
    if solver_stats is not None:
        meta["solver_stats"] = dict(solver_stats)
    meta["created_utc"] = utc_timestamp()
    meta["software_versions"] = software_versions()
    meta.update(extra)
    return meta


def _json_default(obj: Any) -> Any:
    """Convert numpy and path objects for :func:`json.dumps`."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


def _to_json(obj: Any, what: str) -> str:
    """Serialise ``obj`` to JSON or raise ArtifactError naming ``what``."""
    try:
        return json.dumps(obj, default=_json_default)
    except (TypeError, ValueError) as e:
        raise ArtifactError(f"{what} is not JSON-serializable: {e}") from None


def _normalise_json(obj: Any, what: str) -> Any:
    """Return ``obj`` as it comes back from a JSON round trip."""
    return json.loads(_to_json(obj, what))


# --------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------


def _frozen_array(value: ArrayLike, field: str, dtype: type = np.float64) -> NDArray[Any]:
    """Copy ``value`` into a read-only array of ``dtype``."""
    try:
        arr: NDArray[Any] = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as e:
        raise ArtifactError(
            f"{field}: cannot convert to a {np.dtype(dtype).name} array: {e}"
        ) from None
    arr.setflags(write=False)
    return arr


def _check_shape(arr: NDArray[Any], field: str, expected: tuple[int, ...], names: str) -> None:
    """Raise ArtifactError unless ``arr.shape == expected`` (``names`` like ``"(N, n)"``)."""
    if arr.shape != expected:
        raise ArtifactError(f"{field}: expected shape {names} = {expected}, got {arr.shape}")


def _check_time(t: FloatArray, field: str) -> None:
    """Require a non-empty, finite, strictly increasing 1-D time vector."""
    if t.ndim != 1 or t.shape[0] < 1:
        raise ArtifactError(f"{field}: expected shape (N,) with N >= 1, got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ArtifactError(f"{field}: contains non-finite values")
    if t.shape[0] > 1:
        steps = np.diff(t)
        if not np.all(steps > 0):
            k = int(np.argmax(steps <= 0))
            raise ArtifactError(
                f"{field}: must be strictly increasing; t[{k}] = {t[k]!r} >= "
                f"t[{k + 1}] = {t[k + 1]!r}"
            )


def _check_joint_names(names: Sequence[str], field: str) -> list[str]:
    """Return ``names`` as a list of unique, non-empty strings."""
    if isinstance(names, str):
        raise ArtifactError(f"{field}: expected a list of str, got a single str {names!r}")
    out = list(names)
    if not out:
        raise ArtifactError(f"{field}: must name at least one joint")
    for name in out:
        if not isinstance(name, str) or not name:
            raise ArtifactError(f"{field}: every joint name must be a non-empty str, got {name!r}")
    if len(set(out)) != len(out):
        dups = sorted({n for n in out if out.count(n) > 1})
        raise ArtifactError(f"{field}: duplicate joint names {dups}")
    return out


def _check_segments(segments: Sequence[Segment], field: str) -> list[Segment]:
    """Return ``segments`` as a list, requiring Segment instances."""
    out = list(segments)
    for i, seg in enumerate(out):
        if not isinstance(seg, Segment):
            raise ArtifactError(f"{field}[{i}]: expected a Segment, got {type(seg).__name__}")
    return out


def _float_field(arr: ArrayLike, field: str, shape: tuple[int, ...], names: str) -> FloatArray:
    """Convert to a read-only float array and check its shape."""
    out = _frozen_array(arr, field)
    _check_shape(out, field, shape, names)
    return out


def _require_finite(arr: FloatArray, field: str) -> None:
    """Raise ArtifactError if ``arr`` has NaN or inf."""
    if not np.all(np.isfinite(arr)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ArtifactError(f"{field}: contains non-finite values (first at index {idx})")


def _arrays_equal(a: NDArray[Any] | None, b: NDArray[Any] | None) -> bool:
    """Exact equality of two optional arrays, NaN equal to NaN."""
    if a is None or b is None:
        return a is None and b is None
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    return bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))


def _segments_repr(segments: Sequence[Segment], limit: int = 3) -> str:
    """Short ``[A->B, B->C, ... (+n)]`` listing."""
    names = [s.name for s in segments[:limit]]
    if len(segments) > limit:
        names.append(f"... (+{len(segments) - limit})")
    return "[" + ", ".join(names) + "]"


# --------------------------------------------------------------------------------------
# Segment
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Segment:
    """A motion segment between two named waypoints.

    Attributes:
        name: Segment name, by convention ``f"{start}->{end}"`` (see :meth:`between`).
        start: Name of the waypoint the segment starts at.
        end: Name of the waypoint the segment ends at.
        t0: Start time [s].
        t1: End time [s], ``t1 >= t0``.
    """

    name: str
    start: str
    end: str
    t0: float
    t1: float

    def __post_init__(self) -> None:
        for field in ("name", "start", "end"):
            if not isinstance(getattr(self, field), str):
                raise ArtifactError(
                    f"Segment.{field}: expected str, got {type(getattr(self, field)).__name__}"
                )
        for field in ("t0", "t1"):
            value = getattr(self, field)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ArtifactError(f"Segment.{field}: expected a number, got {value!r}") from None
            if not math.isfinite(value):
                raise ArtifactError(f"Segment.{field}: must be finite, got {value!r}")
            object.__setattr__(self, field, value)
        if self.t1 < self.t0:
            raise ArtifactError(
                f"Segment {self.name!r}: t1 = {self.t1!r} s is before t0 = {self.t0!r} s"
            )

    @classmethod
    def between(cls, start: str, end: str, t0: float, t1: float) -> Segment:
        """Build the segment ``start->end`` on ``[t0, t1]`` [s]."""
        return cls(name=f"{start}->{end}", start=start, end=end, t0=t0, t1=t1)

    @property
    def duration(self) -> float:
        """Segment duration ``t1 - t0`` [s]."""
        return self.t1 - self.t0

    def to_dict(self) -> dict[str, Any]:
        """Return the JSON form ``{"name", "start", "end", "t0", "t1"}``."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Segment:
        """Inverse of :meth:`to_dict`; raises ArtifactError on missing keys."""
        keys = ("name", "start", "end", "t0", "t1")
        if not isinstance(d, Mapping):
            raise ArtifactError(f"segment: expected a mapping, got {type(d).__name__}")
        missing = [k for k in keys if k not in d]
        if missing:
            raise ArtifactError(f"segment {dict(d)!r}: missing keys {missing}")
        return cls(**{k: d[k] for k in keys})


# --------------------------------------------------------------------------------------
# File reading / writing
# --------------------------------------------------------------------------------------


def _with_ext(path: str | os.PathLike[str]) -> Path:
    """``path`` with ``.npz`` appended unless it already ends in ``.npz``."""
    p = Path(path)
    return p if p.suffix == _EXT else p.with_name(p.name + _EXT)


def _resolve_existing(path: str | os.PathLike[str]) -> Path:
    """The file to load: ``path`` itself, or ``path + ".npz"`` if only that exists."""
    p = Path(path)
    if not p.exists() and p.suffix != _EXT and _with_ext(p).exists():
        return _with_ext(p)
    return p


def _write_npz(
    path: str | os.PathLike[str],
    header: dict[str, Any],
    arrays: dict[str, NDArray[Any]],
    compress: bool,
) -> Path:
    """Write ``arrays`` and the JSON ``header`` atomically; return the written path."""
    target = _with_ext(path)
    payload: dict[str, NDArray[Any]] = {_META_KEY: np.array(_to_json(header, "metadata"))}
    payload.update(arrays)
    savez = np.savez_compressed if compress else np.savez
    with atomic_path(target) as tmp, open(tmp, "wb") as f:
        savez(f, **payload)  # type: ignore[arg-type]
    return target


def _read_npz(
    path: str | os.PathLike[str], max_bytes: int = MAX_FILE_BYTES
) -> tuple[Path, dict[str, Any], dict[str, Any]]:
    """Read a safemotion ``.npz``: return (path, header, arrays), header checked. Only a
    regular file of at most ``max_bytes`` bytes whose arrays hold at most ``max_bytes``
    bytes uncompressed is read (checked before any array is).

    Raises:
        ArtifactError: Missing or unreadable file, not a regular file, too large, no/invalid
            header, unknown format or unsupported version.
    """
    p = _resolve_existing(path)
    if not p.exists():
        raise ArtifactError(f"{p}: no such file")
    if p.is_dir():
        raise ArtifactError(f"{p}: is a directory, not a safemotion artifact")
    regular_file(p, max_bytes)
    _check_unpacked_size(p, max_bytes)
    try:
        loaded = np.load(p, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):  # a bare .npy array
            raise ArtifactError(f"{p}: not a safemotion artifact (a single .npy array)")
        with loaded as npz:
            arrays = {key: npz[key] for key in npz.files}
    except ArtifactError:
        raise
    except Exception as e:  # zipfile.BadZipFile, OSError, ValueError, EOFError, zlib.error...
        raise ArtifactError(
            f"{p}: cannot read as a safemotion .npz file ({type(e).__name__}: {e})"
        ) from e
    raw = arrays.pop(_META_KEY, None)
    if raw is None:
        raise ArtifactError(f"{p}: not a safemotion artifact (no {_META_KEY!r} entry)")
    try:
        header = json.loads(str(raw[()]))
    except (ValueError, IndexError, TypeError) as e:
        raise ArtifactError(f"{p}: corrupt {_META_KEY!r} header: {e}") from None
    if not isinstance(header, dict):
        raise ArtifactError(f"{p}: corrupt {_META_KEY!r} header: not a JSON object")
    _check_header(p, header)
    return p, header, arrays


def _check_unpacked_size(path: Path, max_bytes: int) -> None:
    """Refuse a zip whose members hold more than ``max_bytes`` bytes uncompressed."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            total = sum(info.file_size for info in zf.infolist())
    except (zipfile.BadZipFile, OSError, ValueError):
        return  # not a zip: np.load reports it below
    if total > max_bytes:
        raise ArtifactError(
            f"{path}: its arrays hold {total / 2**20:.4g} MiB uncompressed, more than the limit "
            f"of {max_bytes / 2**20:.4g} MiB (safemotion evaluate --max-file-mb N raises it)"
        )


def _check_header(path: Path, header: Mapping[str, Any]) -> None:
    """Check the ``format`` and ``format_version`` entries of a header."""
    fmt = header.get("format")
    if fmt not in _FORMATS:
        raise ArtifactError(
            f"{path}: unknown artifact format {fmt!r}; supported formats: {', '.join(_FORMATS)}"
        )
    version = header.get("format_version")
    supported = ", ".join(str(v) for v in SUPPORTED_VERSIONS)
    if isinstance(version, bool) or not isinstance(version, int):
        raise ArtifactError(
            f"{path}: {fmt} file has invalid format_version {version!r}; "
            f"supported versions: {supported}"
        )
    if version not in SUPPORTED_VERSIONS:
        hint = " (written by a newer safemotion? upgrade it)" if version > FORMAT_VERSION else ""
        raise ArtifactError(
            f"{path}: {fmt} format_version {version} is not supported{hint}; "
            f"supported versions: {supported}"
        )


def _check_kind(path: Path, header: Mapping[str, Any], expected: str, cls_name: str) -> None:
    """Raise ArtifactError if the file holds the other kind of artifact."""
    found = header["format"]
    if found != expected:
        other = "Log" if found == LOG_FORMAT else "Plan"
        raise ArtifactError(
            f"{path}: is a {found} file, not a {expected}; "
            f"use {other}.load() or load_artifact() instead of {cls_name}.load()"
        )


def _require_arrays(path: Path, arrays: Mapping[str, Any], names: Sequence[str], kind: str) -> None:
    """Raise ArtifactError naming the required arrays that are missing."""
    missing = [n for n in names if n not in arrays]
    if missing:
        raise ArtifactError(f"{path}: {kind} file is missing required arrays: {', '.join(missing)}")


def _header_get(path: Path, header: Mapping[str, Any], key: str, kind: type, default: Any) -> Any:
    """Return ``header[key]`` (or ``default``), checking its JSON type."""
    value = header.get(key, default)
    if not isinstance(value, kind):
        raise ArtifactError(
            f"{path}: header entry {key!r} should be a {kind.__name__}, got {type(value).__name__}"
        )
    return value


def _load_segments(path: Path, header: Mapping[str, Any]) -> list[Segment]:
    """Parse the ``segments`` header entry."""
    raw = _header_get(path, header, "segments", list, [])
    try:
        return [Segment.from_dict(d) for d in raw]
    except (ArtifactError, TypeError) as e:
        raise ArtifactError(f"{path}: bad segments entry: {e}") from None


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check the JSON header of a Plan or Log file without building the object.

    Args:
        path: A ``.npz`` artifact (``.npz`` may be omitted).

    Returns:
        The header dict (``format``, ``format_version``, ``joint_names``, ``segments``,
        ``meta``, ...).

    Raises:
        ArtifactError: Missing/corrupt file, unknown format or unsupported version.
    """
    return _read_npz(path)[1]


# --------------------------------------------------------------------------------------
# Plan
# --------------------------------------------------------------------------------------


def uniform_grid(t0: float, t1: float, dt: float) -> FloatArray:
    """``t0 + k dt`` [s] up to and including ``t1``, shape (K,): the last step shorter when
    the duration is not a multiple of ``dt`` (one shorter than ``1e-6 dt`` is merged)."""
    n_steps = int(math.floor((t1 - t0) / dt + 1e-9))
    grid = t0 + np.arange(n_steps + 1, dtype=np.float64) * dt
    if t1 - grid[-1] > 1e-6 * dt:
        grid = np.append(grid, t1)
    else:
        grid[-1] = t1
    return grid


class _Artifact:
    """What a Plan and a Log share: loading from the ``.npz`` file :meth:`save` wrote."""

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Self:
        """Load a file written by ``save`` (a Plan file into a Plan, a Log file into a Log).

        Args:
            path: The ``.npz`` file (``.npz`` may be omitted).

        Raises:
            ArtifactError: Missing or corrupt file, unknown format or version, the other
                kind of artifact, missing arrays or invalid content.
        """
        p, header, arrays = _read_npz(path)
        return cls._from_parts(p, header, arrays)

    @classmethod
    def _from_parts(cls, p: Path, header: dict[str, Any], arrays: dict[str, Any]) -> Self:
        raise NotImplementedError

    @classmethod
    def _built(cls, p: Path, **fields: Any) -> Self:
        """``cls(**fields)``, an :class:`ArtifactError` naming the file ``p``."""
        try:
            return cls(**fields)
        except ArtifactError as e:
            if str(e).startswith(str(p)):
                raise
            raise ArtifactError(f"{p}: {e}") from None


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Plan(_Artifact):
    """A planned joint trajectory sampled at N knots for n joints.

    Interpolation between knots (``interpolation``):

    * ``"piecewise_constant_acceleration"`` (default): q̈ is constant, equal to ``qdd[k]``,
      on ``[t[k], t[k+1])``; for ``dt = t - t[k]``
      ``q = q[k] + qd[k] dt + ½ qdd[k] dt²`` and ``qd = qd[k] + qdd[k] dt``. The knots are
      consistent (the trajectory is C¹) when integrating interval k reproduces
      ``q[k+1], qd[k+1]`` (see :meth:`knot_defect`). ``qdd[-1]`` is the acceleration at
      ``t[-1]`` only.
    * ``"linear"``: q and q̇ are linearly interpolated between knots, q̈ is piecewise
      constant as above.

    Arrays are stored as read-only float64 copies.

    Attributes:
        t: Knot times, shape (N,), finite and strictly increasing [s].
        q: Joint positions, shape (N, n) [rad | m].
        qd: Joint velocities, shape (N, n) [rad/s | m/s].
        qdd: Joint accelerations, shape (N, n) [rad/s² | m/s²].
        tau: Joint torques/forces, shape (N, n) [N m | N].
        joint_names: n unique joint names, the column order of the arrays.
        segments: Waypoint-to-waypoint segments, each within ``[t[0], t[-1]]``.
        interpolation: One of :data:`INTERPOLATIONS`.
        meta: Free JSON-compatible metadata (see the module docstring).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    tau: FloatArray
    joint_names: list[str]
    segments: list[Segment] = dataclasses.field(default_factory=list)
    interpolation: str = "piecewise_constant_acceleration"
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)

    FORMAT: ClassVar[str] = PLAN_FORMAT
    _ARRAYS: ClassVar[tuple[str, ...]] = ("t", "q", "qd", "qdd", "tau")

    def __post_init__(self) -> None:
        names = _check_joint_names(self.joint_names, "Plan.joint_names")
        object.__setattr__(self, "joint_names", names)
        t = _frozen_array(self.t, "Plan.t")
        _check_time(t, "Plan.t")
        object.__setattr__(self, "t", t)
        shape = (t.shape[0], len(names))
        for field in ("q", "qd", "qdd", "tau"):
            arr = _float_field(getattr(self, field), f"Plan.{field}", shape, "(N, n)")
            _require_finite(arr, f"Plan.{field}")
            object.__setattr__(self, field, arr)
        if self.interpolation not in INTERPOLATIONS:
            raise ArtifactError(
                "Plan.interpolation: "
                + unknown_choice("interpolation", self.interpolation, INTERPOLATIONS)
            )
        segments = _check_segments(self.segments, "Plan.segments")
        tol = 1e-9 * max(1.0, abs(float(t[0])), abs(float(t[-1])))
        for seg in segments:
            if seg.t0 < t[0] - tol or seg.t1 > t[-1] + tol:
                raise ArtifactError(
                    f"Plan.segments: segment {seg.name!r} [{seg.t0}, {seg.t1}] s lies outside "
                    f"the plan's time range [{t[0]}, {t[-1]}] s"
                )
        object.__setattr__(self, "segments", segments)
        if not isinstance(self.meta, Mapping):
            raise ArtifactError(f"Plan.meta: expected a dict, got {type(self.meta).__name__}")
        object.__setattr__(self, "meta", _normalise_json(dict(self.meta), "Plan.meta"))

    # -- properties -----------------------------------------------------------------

    @property
    def duration(self) -> float:
        """Duration ``t[-1] - t[0]`` [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return len(self.joint_names)

    @property
    def n_samples(self) -> int:
        """Number of knots N."""
        return int(self.t.shape[0])

    # -- evaluation -----------------------------------------------------------------

    def sample(self, t_query: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate the plan exactly under its interpolation.

        Query times are clamped to ``[t[0], t[-1]]``. At a knot ``t[k]`` the stored knot
        values are returned exactly; at and after ``t[-1]`` the last knot.

        Args:
            t_query: Query times, shape (M,) (or any shape S; a scalar gives S = ()) [s].

        Returns:
            ``(q, qd, qdd)``, each of shape (M, n) (generally S + (n,)).

        Raises:
            ArtifactError: If a query time is NaN.
        """
        tq = np.asarray(t_query, dtype=np.float64)
        shape = tq.shape
        tq = tq.reshape(-1)
        if np.any(np.isnan(tq)):
            raise ArtifactError("Plan.sample: t_query contains NaN")
        n = self.n_joints
        out_shape = (*shape, n)
        t = self.t
        if t.shape[0] == 1:
            rep = [
                np.broadcast_to(a[0], (tq.shape[0], n)).copy() for a in (self.q, self.qd, self.qdd)
            ]
            return rep[0].reshape(out_shape), rep[1].reshape(out_shape), rep[2].reshape(out_shape)
        tq = np.clip(tq, t[0], t[-1])
        k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.shape[0] - 2)
        dt = (tq - t[k])[:, None]
        qdd = self.qdd[k].copy()
        if self.interpolation == "piecewise_constant_acceleration":
            q = self.q[k] + self.qd[k] * dt + 0.5 * self.qdd[k] * dt**2
            qd = self.qd[k] + self.qdd[k] * dt
        else:  # linear
            s = dt / (t[k + 1] - t[k])[:, None]
            q = self.q[k] + (self.q[k + 1] - self.q[k]) * s
            qd = self.qd[k] + (self.qd[k + 1] - self.qd[k]) * s
        end = tq >= t[-1]
        q[end], qd[end], qdd[end] = self.q[-1], self.qd[-1], self.qdd[-1]
        return q.reshape(out_shape), qd.reshape(out_shape), qdd.reshape(out_shape)

    def knot_defect(self) -> tuple[float, float]:
        """Largest mismatch between each knot and the integration of the interval before it.

        For ``"piecewise_constant_acceleration"`` this is
        ``max |q[k+1] - (q[k] + qd[k] h + ½ qdd[k] h²)|`` [rad | m] and
        ``max |qd[k+1] - (qd[k] + qdd[k] h)|`` [rad/s | m/s] with ``h = t[k+1] - t[k]``;
        both are ~0 for a C¹ plan. For ``"linear"`` both are 0 by construction.

        Returns:
            ``(position defect, velocity defect)``.
        """
        if self.n_samples < 2 or self.interpolation == "linear":
            return 0.0, 0.0
        h = np.diff(self.t)[:, None]
        q_end = self.q[:-1] + self.qd[:-1] * h + 0.5 * self.qdd[:-1] * h**2
        qd_end = self.qd[:-1] + self.qdd[:-1] * h
        return (
            float(np.max(np.abs(self.q[1:] - q_end))),
            float(np.max(np.abs(self.qd[1:] - qd_end))),
        )

    def resample(self, dt: float = 1e-3) -> Plan:
        """Return a new Plan on the uniform grid ``t[0] + k dt`` that includes ``t[-1]``.

        If the duration is not a multiple of ``dt`` the last step is shorter (a final step
        shorter than ``1e-6 dt`` is merged instead). q, q̇, q̈ are exact samples
        (:meth:`sample`); ``tau`` is linearly interpolated between the original knots and
        is therefore exact only at them (recompute it with inverse dynamics where that
        matters). Segments, interpolation and meta are kept; ``meta["resample_dt"]`` is set.
        Note that the new knots generally do not include the old ones, so evaluating the
        resampled plan between its knots is not exact with respect to the original.

        Args:
            dt: Grid step [s], > 0.

        Returns:
            The resampled Plan.

        Raises:
            ArtifactError: If ``dt`` is not a positive finite number.
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ArtifactError(f"Plan.resample: dt must be a positive finite number, got {dt!r}")
        grid = uniform_grid(float(self.t[0]), float(self.t[-1]), dt)
        q, qd, qdd = self.sample(grid)
        tau = np.column_stack(
            [np.interp(grid, self.t, self.tau[:, j]) for j in range(self.n_joints)]
        )
        meta = dict(self.meta)
        meta["resample_dt"] = float(dt)
        return Plan(
            t=grid,
            q=q,
            qd=qd,
            qdd=qdd,
            tau=tau,
            joint_names=list(self.joint_names),
            segments=list(self.segments),
            interpolation=self.interpolation,
            meta=meta,
        )

    # -- persistence ----------------------------------------------------------------

    def _header(self) -> dict[str, Any]:
        return {
            "format": PLAN_FORMAT,
            "format_version": FORMAT_VERSION,
            "joint_names": list(self.joint_names),
            "segments": [s.to_dict() for s in self.segments],
            "interpolation": self.interpolation,
            "meta": self.meta,
        }

    def save(self, path: str | os.PathLike[str], *, compress: bool = False) -> Path:
        """Save atomically as ``.npz`` (appended to ``path`` unless already there).

        Args:
            path: Destination; parent directories are created.
            compress: Use zip deflate compression.

        Returns:
            The path actually written.
        """
        arrays = {name: getattr(self, name) for name in self._ARRAYS}
        return _write_npz(path, self._header(), arrays, compress)

    @classmethod
    def _from_parts(cls, p: Path, header: dict[str, Any], arrays: dict[str, Any]) -> Plan:
        _check_kind(p, header, PLAN_FORMAT, "Plan")
        _require_arrays(p, arrays, cls._ARRAYS, PLAN_FORMAT)
        return cls._built(
            p,
            **{name: arrays[name] for name in cls._ARRAYS},
            joint_names=_header_get(p, header, "joint_names", list, None),
            segments=_load_segments(p, header),
            interpolation=_header_get(
                p, header, "interpolation", str, "piecewise_constant_acceleration"
            ),
            meta=_header_get(p, header, "meta", dict, {}),
        )

    # -- dunder ---------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented
        return (
            all(_arrays_equal(getattr(self, a), getattr(other, a)) for a in self._ARRAYS)
            and self.joint_names == other.joint_names
            and self.segments == other.segments
            and self.interpolation == other.interpolation
            and self.meta == other.meta
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Plan({self.n_joints} joints, {self.n_samples} knots, {self.duration:.3f} s, "
            f"{self.interpolation}, segments={_segments_repr(self.segments)})"
        )


# --------------------------------------------------------------------------------------
# Log
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False, repr=False)
class Log(_Artifact):
    """A controller log: T samples (nominally at 1 kHz) for n joints.

    Arrays are stored as read-only copies (float64; ``qp_status`` int64). Non-finite
    values are allowed in the series (a diverged run is still worth logging) except in
    ``t``.

    Attributes:
        t: Sample times, shape (T,), finite and strictly increasing [s].
        q: Measured joint positions, shape (T, n) [rad | m].
        qd: Measured joint velocities, shape (T, n) [rad/s | m/s].
        tau: Commanded joint torques/forces, shape (T, n) [N m | N].
        joint_names: n unique joint names, the column order of the arrays.
        segments: Waypoint-to-waypoint segments (from the executed plan).
        meta: Free JSON-compatible metadata (see the module docstring).
        poi: Per point of interest: ``{"v": (T, 3) velocity in world [m/s],
            "m_u": (T,) reflected mass [kg], "v_safe": (T,) safe speed the controller
            believed [m/s]}``. Extra per-POI series are allowed if their first axis has
            length T and their key is a Python identifier.
        rcm_error: Remote-centre-of-motion error, shape (T, 2) [m], or None.
        controller_step_us: Controller computation time per step, shape (T,) [µs], or None.
        qp_status: QP solver status code per step, shape (T,) int, or None.
        qp_status_names: Meaning of the ``qp_status`` codes, code -> name.
        events: Events, each a dict with at least ``time`` [s] (float), ``kind`` (str)
            and ``message`` (str); further JSON-compatible keys are kept.
        series: Further named controller series, each with first axis T (e.g. the path
            parameter, the reference pose), stored as float arrays.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    tau: FloatArray
    joint_names: list[str]
    segments: list[Segment] = dataclasses.field(default_factory=list)
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    poi: dict[str, dict[str, FloatArray]] = dataclasses.field(default_factory=dict)
    rcm_error: FloatArray | None = None
    controller_step_us: FloatArray | None = None
    qp_status: NDArray[np.int64] | None = None
    qp_status_names: dict[int, str] = dataclasses.field(default_factory=dict)
    events: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    series: dict[str, FloatArray] = dataclasses.field(default_factory=dict)

    FORMAT: ClassVar[str] = LOG_FORMAT
    _ARRAYS: ClassVar[tuple[str, ...]] = ("t", "q", "qd", "tau")
    _OPTIONAL: ClassVar[tuple[str, ...]] = ("rcm_error", "controller_step_us", "qp_status")

    def __post_init__(self) -> None:
        names = _check_joint_names(self.joint_names, "Log.joint_names")
        object.__setattr__(self, "joint_names", names)
        t = _frozen_array(self.t, "Log.t")
        _check_time(t, "Log.t")
        object.__setattr__(self, "t", t)
        T = t.shape[0]
        for field in ("q", "qd", "tau"):
            arr = _float_field(getattr(self, field), f"Log.{field}", (T, len(names)), "(T, n)")
            object.__setattr__(self, field, arr)
        if self.rcm_error is not None:
            arr = _float_field(self.rcm_error, "Log.rcm_error", (T, 2), "(T, 2)")
            object.__setattr__(self, "rcm_error", arr)
        if self.controller_step_us is not None:
            arr = _float_field(self.controller_step_us, "Log.controller_step_us", (T,), "(T,)")
            object.__setattr__(self, "controller_step_us", arr)
        if self.qp_status is not None:
            object.__setattr__(self, "qp_status", self._int_series(self.qp_status, T))
        object.__setattr__(self, "poi", self._check_poi(self.poi, T))
        checked: dict[str, FloatArray] = {}
        for key, value in dict(self.series).items():
            arr = _frozen_array(value, f"Log.series.{key}")
            if arr.ndim < 1 or arr.shape[0] != T or not str(key).isidentifier():
                raise ArtifactError(
                    f"Log.series.{key}: expected an identifier key and first "
                    f"axis T = {T}, got shape {arr.shape}"
                )
            checked[str(key)] = arr
        object.__setattr__(self, "series", checked)
        object.__setattr__(self, "segments", _check_segments(self.segments, "Log.segments"))
        object.__setattr__(self, "qp_status_names", self._check_status_names(self.qp_status_names))
        object.__setattr__(self, "events", self._check_events(self.events))
        if not isinstance(self.meta, Mapping):
            raise ArtifactError(f"Log.meta: expected a dict, got {type(self.meta).__name__}")
        object.__setattr__(self, "meta", _normalise_json(dict(self.meta), "Log.meta"))

    @staticmethod
    def _int_series(value: ArrayLike, T: int) -> NDArray[np.int64]:
        raw = np.asarray(value)
        if raw.dtype.kind == "f":
            if not np.all(np.isfinite(raw)) or not np.all(raw == np.round(raw)):
                raise ArtifactError(
                    "Log.qp_status: expected integer codes, got non-integral floats"
                )
        elif raw.dtype.kind not in "iub":
            raise ArtifactError(f"Log.qp_status: expected integer codes, got dtype {raw.dtype}")
        arr = _frozen_array(raw, "Log.qp_status", np.int64)
        _check_shape(arr, "Log.qp_status", (T,), "(T,)")
        return arr

    @staticmethod
    def _check_poi(
        poi: Mapping[str, Mapping[str, ArrayLike]], T: int
    ) -> dict[str, dict[str, FloatArray]]:
        if not isinstance(poi, Mapping):
            raise ArtifactError(f"Log.poi: expected a dict, got {type(poi).__name__}")
        out: dict[str, dict[str, FloatArray]] = {}
        for name, series in poi.items():
            where = f"Log.poi[{name!r}]"
            if not isinstance(name, str) or not name:
                raise ArtifactError(f"Log.poi: POI names must be non-empty str, got {name!r}")
            if not isinstance(series, Mapping):
                raise ArtifactError(
                    f"{where}: expected a dict of arrays, got {type(series).__name__}"
                )
            missing = [k for k in _POI_REQUIRED if k not in series]
            if missing:
                raise ArtifactError(f"{where}: missing required series: {', '.join(missing)}")
            checked: dict[str, FloatArray] = {}
            for key, value in series.items():
                field = f"{where}[{key!r}]"
                if not isinstance(key, str) or not _IDENT.match(key):
                    raise ArtifactError(f"{where}: series key {key!r} is not a Python identifier")
                arr = _frozen_array(value, field)
                if key == "v":
                    _check_shape(arr, field, (T, 3), "(T, 3)")
                elif key in _POI_REQUIRED:
                    _check_shape(arr, field, (T,), "(T,)")
                elif arr.ndim < 1 or arr.shape[0] != T:
                    raise ArtifactError(
                        f"{field}: expected shape (T, ...) with T = {T}, got {arr.shape}"
                    )
                checked[key] = arr
            out[name] = checked
        return out

    @staticmethod
    def _check_status_names(names: Mapping[Any, str]) -> dict[int, str]:
        if not isinstance(names, Mapping):
            raise ArtifactError(f"Log.qp_status_names: expected a dict, got {type(names).__name__}")
        out: dict[int, str] = {}
        for code, label in names.items():
            try:
                icode = int(code)
            except (TypeError, ValueError):
                raise ArtifactError(f"Log.qp_status_names: code {code!r} is not an int") from None
            if isinstance(code, (float, np.floating)) and icode != code:
                raise ArtifactError(f"Log.qp_status_names: code {code!r} is not an int")
            if not isinstance(label, str):
                raise ArtifactError(f"Log.qp_status_names[{icode}]: expected str, got {label!r}")
            out[icode] = label
        return out

    @staticmethod
    def _check_events(events: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
        out = _normalise_json(
            [dict(e) if isinstance(e, Mapping) else e for e in events], "Log.events"
        )
        for i, ev in enumerate(out):
            where = f"Log.events[{i}]"
            if not isinstance(ev, dict):
                raise ArtifactError(f"{where}: expected a dict, got {type(ev).__name__}")
            missing = [k for k in ("time", "kind", "message") if k not in ev]
            if missing:
                raise ArtifactError(f"{where}: missing keys: {', '.join(missing)}")
            if isinstance(ev["time"], bool) or not isinstance(ev["time"], (int, float)):
                raise ArtifactError(f"{where}['time']: expected a number [s], got {ev['time']!r}")
            ev["time"] = float(ev["time"])
            for key in ("kind", "message"):
                if not isinstance(ev[key], str):
                    raise ArtifactError(f"{where}[{key!r}]: expected str, got {ev[key]!r}")
        return out

    # -- properties -----------------------------------------------------------------

    @property
    def duration(self) -> float:
        """Duration ``t[-1] - t[0]`` [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def dt(self) -> float:
        """Nominal sample period: the median of ``diff(t)`` [s]; NaN if T < 2."""
        if self.t.shape[0] < 2:
            return math.nan
        return float(np.median(np.diff(self.t)))

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return len(self.joint_names)

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return int(self.t.shape[0])

    # -- persistence ----------------------------------------------------------------

    def _header_and_arrays(self) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        arrays: dict[str, NDArray[Any]] = {name: getattr(self, name) for name in self._ARRAYS}
        for name in self._OPTIONAL:
            value = getattr(self, name)
            if value is not None:
                arrays[name] = value
        poi_index = []
        for i, (name, series) in enumerate(self.poi.items()):
            poi_index.append({"name": name, "keys": list(series)})
            for key, arr in series.items():
                arrays[f"poi.{i}.{key}"] = arr
        for key, arr in self.series.items():
            arrays[f"series.{key}"] = arr
        header = {
            "format": LOG_FORMAT,
            "format_version": FORMAT_VERSION,
            "joint_names": list(self.joint_names),
            "segments": [s.to_dict() for s in self.segments],
            "poi": poi_index,
            "series": list(self.series),
            "qp_status_names": {str(k): v for k, v in self.qp_status_names.items()},
            "events": self.events,
            "meta": self.meta,
        }
        return header, arrays

    def save(self, path: str | os.PathLike[str], *, compress: bool = False) -> Path:
        """Save atomically as ``.npz`` (appended to ``path`` unless already there).

        Args:
            path: Destination; parent directories are created.
            compress: Use zip deflate compression.

        Returns:
            The path actually written.
        """
        header, arrays = self._header_and_arrays()
        return _write_npz(path, header, arrays, compress)

    @classmethod
    def _from_parts(cls, p: Path, header: dict[str, Any], arrays: dict[str, Any]) -> Log:
        _check_kind(p, header, LOG_FORMAT, "Log")
        poi_index = _header_get(p, header, "poi", list, [])
        required = list(cls._ARRAYS)
        for i, entry in enumerate(poi_index):
            if not isinstance(entry, dict) or "name" not in entry or "keys" not in entry:
                raise ArtifactError(f"{p}: bad poi header entry {entry!r}")
            required += [f"poi.{i}.{key}" for key in entry["keys"]]
        series_keys = _header_get(p, header, "series", list, [])
        required += [f"series.{key}" for key in series_keys]
        _require_arrays(p, arrays, required, LOG_FORMAT)
        poi = {
            entry["name"]: {key: arrays[f"poi.{i}.{key}"] for key in entry["keys"]}
            for i, entry in enumerate(poi_index)
        }
        return cls._built(
            p,
            **{name: arrays[name] for name in cls._ARRAYS},
            joint_names=_header_get(p, header, "joint_names", list, None),
            segments=_load_segments(p, header),
            meta=_header_get(p, header, "meta", dict, {}),
            poi=poi,
            rcm_error=arrays.get("rcm_error"),
            controller_step_us=arrays.get("controller_step_us"),
            qp_status=arrays.get("qp_status"),
            qp_status_names=_header_get(p, header, "qp_status_names", dict, {}),
            events=_header_get(p, header, "events", list, []),
            series={key: arrays[f"series.{key}"] for key in series_keys},
        )

    # -- dunder ---------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Log):
            return NotImplemented
        if self.poi.keys() != other.poi.keys() or any(
            self.poi[n].keys() != other.poi[n].keys()
            or not all(_arrays_equal(a, other.poi[n][k]) for k, a in self.poi[n].items())
            for n in self.poi
        ):
            return False
        return (
            all(
                _arrays_equal(getattr(self, a), getattr(other, a))
                for a in self._ARRAYS + self._OPTIONAL
            )
            and self.joint_names == other.joint_names
            and self.segments == other.segments
            and self.meta == other.meta
            and self.qp_status_names == other.qp_status_names
            and self.events == other.events
            and self.series.keys() == other.series.keys()
            and all(_arrays_equal(a, other.series[k]) for k, a in self.series.items())
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        rate = f" @ {1.0 / self.dt:.0f} Hz" if self.n_samples > 1 else ""
        poi = f", poi={list(self.poi)}" if self.poi else ""
        events = f", {len(self.events)} events" if self.events else ""
        return (
            f"Log({self.n_joints} joints, {self.n_samples} samples{rate}, "
            f"{self.duration:.3f} s, segments={_segments_repr(self.segments)}{poi}{events})"
        )


# --------------------------------------------------------------------------------------
# Dispatch
# --------------------------------------------------------------------------------------


def load_artifact(path: str | os.PathLike[str], max_bytes: int = MAX_FILE_BYTES) -> Plan | Log:
    """Load a Plan or a Log, whichever the file holds (dispatch on its ``format``).

    Args:
        path: The ``.npz`` file (``.npz`` may be omitted).
        max_bytes: The largest file (and the largest uncompressed content) read [bytes].

    Returns:
        The Plan or Log.

    Raises:
        ArtifactError: Missing or corrupt file, unknown format or version, missing arrays
            or invalid content.
    """
    p, header, arrays = _read_npz(path, max_bytes)
    if header["format"] == PLAN_FORMAT:
        return Plan._from_parts(p, header, arrays)
    return Log._from_parts(p, header, arrays)
