"""rodload: estimate the loads along a thin elastic rod from its observed shape.

Cosserat rod model + constrained nonlinear least squares, in Rust; SI units throughout
(m, N, N·m, Pa). The same code path as the ``rodload`` command line, so
``Estimate.to_dict()`` is the JSON of ``rodload estimate`` for the same input.

Example: push a 0.2 m spring-steel wire with 1 N at 120 mm, observe it, estimate the load::

    >>> import rodload
    >>> rod = {"length_m": 0.2, "diameter_m": 1.4e-3,
    ...        "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}
    >>> truth = rodload.simulate({"rod": rod, "point_load": [{"s_m": 0.12, "force_n": [1.0, 0, 0]}]})
    >>> est = rodload.estimate(truth.points_m, rod, model="dirac")
    >>> est.model, est.terms, bool(est.converged)
    ('dirac', 1, True)
    >>> round(float(est.s_m[0]), 2), round(float(est.magnitude_n[0]), 1)
    (0.12, 1.0)

Reference: docs/python.md.
"""

from __future__ import annotations

import copy
import json
import os
from typing import Any, Dict, List, Literal, Mapping, Optional, Sequence, Tuple, Union, cast, overload

import numpy as np
import numpy.typing as npt

from . import _native
from ._errors import InputError, RodloadError
from ._native import Scenario

__all__ = [
    "Base",
    "Estimate",
    "InputError",
    "RodloadError",
    "Scenario",
    "TrackedFrame",
    "Tracker",
    "Truth",
    "estimate",
    "estimate_many",
    "extract",
    "as_scenario",
    "simulate",
    "simulate_frames",
]

__version__: str = _native.__version__

#: What ``rod`` and ``scenario`` arguments accept: a path to a TOML file, a dict of its
#: tables (or of the ``[rod]`` keys alone), or a parsed :class:`Scenario`.
ScenarioLike = Union[str, "os.PathLike[str]", Mapping[str, Any], Scenario]

_Array = npt.NDArray[np.float64]


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not a TOML value")


def as_scenario(value: ScenarioLike) -> Scenario:
    """A validated :class:`Scenario` from a path, a dict, or a Scenario (returned as is).

    A dict holds the TOML file's tables (``{"rod": {...}, "point_load": [...]}``); a dict
    without a ``"rod"`` key is taken as the ``[rod]`` table alone. Parse once and reuse it to
    save the parsing in loops.

    >>> import rodload
    >>> rodload.as_scenario({"length_m": 0.2, "diameter_m": 1.4e-3,
    ...                   "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}).length_m
    0.2
    """
    if isinstance(value, Scenario):
        return value
    if isinstance(value, (str, os.PathLike)):
        return Scenario.from_path(os.fspath(value))
    if isinstance(value, Mapping):
        doc = dict(value) if "rod" in value else {"rod": dict(value)}
        try:
            text = json.dumps(doc, default=_json_default, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise InputError(f"<dict>: {e}") from None
        return Scenario.from_json(text)
    raise InputError(
        f"a rod or scenario is a path, a dict or a rodload.Scenario, not {type(value).__name__}"
    )


def _arc(s_m: Optional[npt.ArrayLike]) -> Optional[_Array]:
    if s_m is None:
        return None
    try:
        a = np.ascontiguousarray(s_m, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"s_m: not an array of numbers ({e})") from None
    if a.ndim != 1:
        raise InputError(f"s_m: an array of shape {a.shape}; expected (N,): one arc length [m] per point")
    return a


def _points(points: npt.ArrayLike, name: str = "points") -> _Array:
    try:
        a = np.ascontiguousarray(points, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"{name}: not an array of numbers ({e})") from None
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(
            f"{name}: an array of shape {a.shape}; expected (N, 3): one row x, y, z [m] per point, "
            "clamp to tip"
        )
    return a


def _float(name: str, v: Any) -> float:
    if isinstance(v, bool):
        raise InputError(f"invalid {name} = {v!r}: give a number")
    try:
        return float(v)
    except (TypeError, ValueError):
        raise InputError(f"invalid {name} = {v!r}: give a number") from None


def _maybe_float(name: str, v: Any) -> Optional[float]:
    return None if v is None else _float(name, v)


def _terms(terms: Union[int, str, None]) -> Optional[int]:
    if isinstance(terms, str):
        if terms.lower() != "auto":
            raise InputError(f"invalid terms = {terms!r}: give a count or \"auto\"")
        return None
    if terms is not None and (isinstance(terms, bool) or not isinstance(terms, (int, np.integer)) or terms < 0):
        raise InputError(f"invalid terms = {terms!r}: give a count (≥ 0) or \"auto\"")
    return None if terms is None else int(terms)


def _count(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise InputError(f"invalid {name} = {v!r}: give a count (≥ 0)")
    return int(v)


def _options(
    model: str,
    terms: Union[int, str, None],
    alpha: float,
    known_base: bool,
    tol_m: Optional[float],
    max_terms: int,
    keep_out_m: Optional[float],
    steps: Union[int, str, None],
    known_tip: bool,
    roughness_tau: Optional[float],
    sparsity: Optional[float],
    prune_z: Optional[float],
    probe: bool,
    noise_sd_m: Optional[float] = None,
    at_discs: bool = False,
    fit_tension: bool = False,
    direction: Optional[Sequence[float]] = None,
    max_force_n: Optional[float] = None,
) -> _native.Options:
    _count("max_terms", max_terms)
    # None or "auto": the estimate chooses its own step count (the CLI's `--steps auto`).
    if isinstance(steps, str) and steps.lower() == "auto":
        steps = None
    if steps is not None:
        _count("steps", steps)
    return _native.Options(
        model=str(model),
        terms=_terms(terms),
        tol_m=_maybe_float("tol_m", tol_m),
        alpha=_float("alpha", alpha),
        known_base=bool(known_base),
        max_terms=int(max_terms),
        keep_out_m=_maybe_float("keep_out_m", keep_out_m),
        steps=None if steps is None else int(steps),
        known_tip=bool(known_tip),
        roughness_tau=_maybe_float("roughness_tau", roughness_tau),
        sparsity=_maybe_float("sparsity", sparsity),
        prune_z=_maybe_float("prune_z", prune_z),
        probe=bool(probe),
        noise_sd_m=_maybe_float("noise_sd_m", noise_sd_m),
        at_discs=bool(at_discs),
        fit_tension=bool(fit_tension),
        direction=_direction(direction),
        max_force_n=_maybe_float("max_force_n", max_force_n),
    )


def _direction(d: Any) -> Optional[List[float]]:
    if d is None:
        return None
    if isinstance(d, (str, bytes)) or not hasattr(d, "__len__"):
        raise InputError(f"invalid direction = {d!r}: give three components [x, y, z], e.g. [0, 0, -1]")
    return [_float("direction", c) for c in np.asarray(d, dtype=object).ravel()]


def _vec(x: Any) -> _Array:
    return np.asarray(x, dtype=np.float64)


def _rows(items: Sequence[Mapping[str, Any]], key: str, width: int) -> _Array:
    return np.asarray([i[key] for i in items], dtype=np.float64).reshape(len(items), width)


class Base:
    """The clamp of an estimate: its pose and the base wrench n(0), m(0)."""

    __slots__ = ("position_m", "euler_xyz_rad", "force_n", "moment_nm")

    def __init__(self, doc: Mapping[str, Any]) -> None:
        #: Clamp position [m], (3,).
        self.position_m: _Array = _vec(doc["position_m"])
        #: Clamp orientation, XYZ Euler angles [rad], (3,).
        self.euler_xyz_rad: _Array = _vec(doc["euler_xyz_rad"])
        #: Base force n(0) [N], (3,): the resultant of the loads for a free tip.
        self.force_n: _Array = _vec(doc["force_n"])
        #: Base moment m(0) [N·m], (3,).
        self.moment_nm: _Array = _vec(doc["moment_nm"])

    def __repr__(self) -> str:
        return f"Base(position_m={self.position_m.tolist()}, force_n={self.force_n.tolist()})"


class _JsonResult:
    """A result held as the CLI's JSON text, parsed on first use: what :class:`Estimate` and
    :class:`TrackedFrame` share. The attributes read a lean text where there is one (the JSON
    without its large arrays, a few kB), the whole JSON only :meth:`to_dict`, ``[key]`` and
    :meth:`keys`."""

    __slots__ = ("_text", "_lean", "_parsed", "_full", "library_s")

    def __init__(self, text: str, library_s: float = float("nan"), lean: Optional[str] = None) -> None:
        self._text = text
        self._lean = lean
        #: Time the Rust library spent on this result, conversions excluded [s].
        self.library_s = library_s
        self._parsed: Optional[Dict[str, Any]] = None
        self._full: Optional[Dict[str, Any]] = None

    @property
    def _doc(self) -> Dict[str, Any]:
        if self._parsed is None:
            self._parsed = json.loads(self._text if self._lean is None else self._lean)
        return self._parsed

    @property
    def _whole(self) -> Dict[str, Any]:
        if self._lean is None:
            return self._doc
        if self._full is None:
            self._full = json.loads(self._text)
        return self._full

    @property
    def model(self) -> str:
        """"dirac" or "fourier": the chosen model."""
        m: str = self._doc["model"]
        return m

    @property
    def terms(self) -> int:
        """Its number of point forces, or its Fourier order N."""
        n: int = self._doc["terms"]
        return n

    @property
    def converged(self) -> bool:
        """Whether the fit converged (and a sequential procedure reached its rule)."""
        c: bool = self._doc["converged"]
        return c

    @property
    def rms_m(self) -> float:
        """RMS distance of the fitted shape from the points [m]."""
        return float(self._doc["rms_m"])

    @property
    def noise_rms_m(self) -> float:
        """Noise RMS estimated from the points alone, or told (``noise_sd_m``) [m]: what a correct model reaches."""
        return float(self._doc["noise_rms_m"])

    def to_dict(self) -> Dict[str, Any]:
        """The CLI's JSON for the same input, as a dict (a copy)."""
        d: Dict[str, Any] = json.loads(self._text)
        return d

    def to_json(self) -> str:
        """The CLI's JSON text (as it prints it, without the final newline)."""
        return self._text

    def __getitem__(self, key: str) -> Any:
        return copy.deepcopy(self._whole[key])

    def keys(self) -> List[str]:
        """The JSON's keys."""
        return list(self._whole)


class Estimate(_JsonResult):
    """The loads estimated from one shape: the content of ``rodload estimate``'s JSON.

    Attributes hold the main results as numpy arrays (SI units); :meth:`to_dict` is the whole
    JSON, equal to the CLI's for the same input; ``est["key"]`` reads one of its keys. The
    attributes parse a lean copy of the JSON on first use (without the fitted rod's profile and a
    Fourier estimate's sampled distribution: a few kB, tens of µs); the whole JSON (100–200 kB,
    about 1 ms) is parsed only by :meth:`to_dict`, ``[key]`` and :meth:`keys`.

    The loads: point forces for ``model == "dirac"``; for ``"fourier"``, the significant
    lobes of the distributed load (each its integral ∫f ds, at its peak).
    """

    __slots__ = ("notes",)

    def __init__(
        self, text: str, notes: Sequence[str] = (), library_s: float = float("nan"), lean: Optional[str] = None
    ) -> None:
        super().__init__(text, library_s, lean)
        #: The notes the CLI prints on stderr (e.g. the Fourier order the points support).
        self.notes: List[str] = list(notes)

    @property
    def s_m(self) -> _Array:
        """Arc length of each reported load [m], (K,)."""
        return _rows(self._doc["loads"], "s_m", 1).reshape(-1)

    @property
    def force_n(self) -> _Array:
        """Each load's force, world frame [N], (K, 3)."""
        return _rows(self._doc["loads"], "force_n", 3)

    @property
    def magnitude_n(self) -> _Array:
        """Its magnitude [N], (K,)."""
        return _rows(self._doc["loads"], "magnitude_n", 1).reshape(-1)

    @property
    def magnitude_sd_n(self) -> _Array:
        """Its 1-σ [N], (K,); NaN where not computed."""
        return np.asarray([self._sd(load) for load in self._doc["loads"]], dtype=np.float64).reshape(-1)

    @property
    def resultant_n(self) -> _Array:
        """The resultant of the estimated loads [N], (3,)."""
        return _vec(self._doc["resultant"]["force_n"])

    @property
    def base(self) -> Base:
        """The fitted clamp and the base wrench."""
        return Base(self._doc["base"])

    def _sd(self, load: Mapping[str, Any]) -> float:
        if "magnitude_sd_n" in load:  # Fourier lobes carry their own
            v = load["magnitude_sd_n"]
            return float("nan") if v is None else float(v)
        cond = self._doc.get("conditioning") or {}
        s = load["s_m"]
        for u in cond.get("loads", []):
            if abs(u["s_m"] - s) <= 1e-12 * (1.0 + abs(s)):
                return float(u["magnitude_sd_n"])
        return float("nan")

    @property
    def adequacy(self) -> Optional[Dict[str, Any]]:
        """Whether the fit explains the data (``consistent``, RMS over the noise, p-values)."""
        a: Optional[Dict[str, Any]] = self._doc.get("adequacy")
        return a

    @property
    def selection(self) -> Optional[Dict[str, Any]]:
        """How the model was chosen (``model="auto"``, ``terms`` auto): candidates, BIC."""
        s: Optional[Dict[str, Any]] = self._doc.get("selection")
        return s

    @property
    def loads(self) -> List[Dict[str, Any]]:
        """The reported loads as the JSON has them (one dict per load)."""
        v: List[Dict[str, Any]] = copy.deepcopy(self._doc["loads"])
        return v

    @property
    def point_s_m(self) -> Optional[_Array]:
        """Fitted arc length of every observed point [m], (N,) (point forces only)."""
        v = self._doc.get("point_s_m")
        return None if v is None else _vec(v)

    @property
    def distribution_s_m(self) -> Optional[_Array]:
        """Arc lengths of the sampled load distribution f(s) [m], (M,) (Fourier only)."""
        d = self._whole.get("distribution")
        return None if d is None else _rows(d, "s_m", 1).reshape(-1)

    @property
    def distribution_n_per_m(self) -> Optional[_Array]:
        """The distributed load f(s), world frame [N/m], (M, 3) (Fourier only)."""
        d = self._whole.get("distribution")
        return None if d is None else _rows(d, "f_n_per_m", 3)

    def __repr__(self) -> str:
        loads = ", ".join(f"{m:.4g} N at {s * 1e3:.1f} mm" for s, m in zip(self.s_m, self.magnitude_n))
        return (
            f"Estimate(model={self.model!r}, terms={self.terms}, loads=[{loads}], "
            f"rms={self.rms_m * 1e3:.4f} mm, converged={self.converged})"
        )


def estimate(
    points: npt.ArrayLike,
    rod: ScenarioLike,
    *,
    model: str = "auto",
    terms: Union[int, str, None] = None,
    known_base: bool = False,
    alpha: float = 0.01,
    tol_m: Optional[float] = None,
    max_terms: int = 6,
    keep_out_m: Optional[float] = None,
    steps: Union[int, str, None] = "auto",
    known_tip: bool = False,
    roughness_tau: Optional[float] = None,
    sparsity: Optional[float] = None,
    prune_z: Optional[float] = None,
    probe: bool = False,
    s_m: Optional[npt.ArrayLike] = None,
    noise_sd_m: Optional[float] = None,
    at_discs: bool = False,
    fit_tension: bool = False,
    direction: Optional[Sequence[float]] = None,
    max_force_n: Optional[float] = None,
) -> Estimate:
    """Estimate the loads along the rod from its observed shape (``rodload estimate``).

    Args:
        points: (N, 3) array of points [m], world frame, ordered from the clamp to the tip.
        rod: the rod: a scenario/rod TOML path, a dict of its tables or of the ``[rod]`` keys,
            or a :class:`Scenario`. Only ``[rod]``, ``[base]`` and known loads (gravity; the
            tip wrench with ``known_tip``) are used, never its pegs or other loads.
        model: ``"dirac"`` (sliding point forces), ``"fourier"`` or ``"auto"`` (both, the
            lower BIC).
        terms: point forces or Fourier order; ``None``/``"auto"``: chosen from the data.
        known_base: the clamp pose is known (the file's ``[base]``), not fitted.
        alpha: false-alarm rate of the sequential procedure's F-test.
        tol_m: the paper's stopping rule instead: the first count with RMS ≤ tol_m [m].
        max_terms: most point forces the sequential procedure tries.
        keep_out_m: keep point forces this far from the clamp [m] (default 5 % of L).
        steps: RK4 steps of the fit's forward model: ``"auto"`` (the coarsest whose
            discretisation error moves no estimate by 1 % of its σ; JSON key ``integration``)
            or a count ≥ 10.
        known_tip: treat the file's ``[tip]`` wrench as known.
        roughness_tau, sparsity, prune_z: Fourier penalties (``None``: the CLI's defaults).
        probe: point forces: probe non-uniqueness (JSON key ``probe``).
        s_m: (N,) each point's measured arc length from the clamp [m] (the CSV's ``s_m``
            column): the points may then begin past the clamp and end before the tip.
        noise_sd_m: the sensor's known noise, each coordinate's 1-σ [m] (``--noise-sd-m``):
            the count test, the adequacy test and σ use it instead of the noise estimated
            from the points (which 10–20 points cannot pin down).
        at_discs: point forces (``model="dirac"``): every force at one of the rod's
            ``[discs]``, chosen among them, not fitted (``--at-discs``; the JSON's ``prior``).
        fit_tension: fit a common scale κ of the rod's ``[[tendon]]`` tensions with the loads,
            each ``tension_n`` being the actuator's command (``--fit-tension``; the JSON's
            ``tension_scale``: κ, its 1-σ and its correlations with the loads).
        direction: point forces (``model="dirac"``): every force along this known world
            direction ``[x, y, z]`` (normalised), F = a d with a signed a (``--direction``; each
            load's ``along_n``, the JSON's ``direction``).
        max_force_n: point forces (``model="dirac"``): every force's magnitude at most this
            [N] (> 0), a constraint of the fit (``--max-force-n``; each load's ``at_bound``).

    Returns:
        An :class:`Estimate`; ``converged`` is False (and the CLI would exit 1) when the
        chosen fit did not converge.

    Raises:
        InputError: bad input (array shape, NaN, a missing rod key, points tip-first, options).
        RodloadError: the estimate failed.

    The GIL is released during the solve: threads estimating different shapes run in parallel.

    >>> import numpy as np, rodload
    >>> rod = {"length_m": 0.2, "diameter_m": 1.4e-3,
    ...        "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}
    >>> rodload.estimate(np.zeros((50, 3)), rod)
    Traceback (most recent call last):
    ...
    rodload._errors.InputError: points: rows 1 and 2 are the same point (duplicated)
    """
    options = _options(
        model, terms, alpha, known_base, tol_m, max_terms, keep_out_m, steps, known_tip,
        roughness_tau, sparsity, prune_z, probe, noise_sd_m, at_discs, fit_tension, direction,
        max_force_n,
    )
    text, lean, notes, library_s = _native.estimate(_points(points), as_scenario(rod), options, _arc(s_m))
    return Estimate(text, notes, library_s, lean)


def estimate_many(
    points: Sequence[npt.ArrayLike],
    rod: ScenarioLike,
    *,
    model: str = "auto",
    terms: Union[int, str, None] = None,
    known_base: bool = False,
    alpha: float = 0.01,
    tol_m: Optional[float] = None,
    max_terms: int = 6,
    keep_out_m: Optional[float] = None,
    steps: Union[int, str, None] = "auto",
    known_tip: bool = False,
    roughness_tau: Optional[float] = None,
    sparsity: Optional[float] = None,
    prune_z: Optional[float] = None,
    probe: bool = False,
    s_m: Optional[Sequence[Optional[npt.ArrayLike]]] = None,
    noise_sd_m: Optional[float] = None,
    at_discs: bool = False,
    fit_tension: bool = False,
    direction: Optional[Sequence[float]] = None,
    max_force_n: Optional[float] = None,
) -> List[Estimate]:
    """:func:`estimate` of many shapes of one rod, on every core (Rust threads, rayon).

    ``s_m``: per shape, its points' measured arc lengths [m] (as :func:`estimate`'s), or None.
    Returns the estimates in the order of ``points``. The first shape that fails (by index)
    raises its exception, its message starting with ``points[i]``.

    >>> import rodload
    >>> rod = {"length_m": 0.2, "diameter_m": 1.4e-3,
    ...        "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}
    >>> shapes = [rodload.simulate({"rod": rod, "point_load": [{"s_m": s, "force_n": [0.5, 0, 0]}]}).points_m
    ...           for s in (0.1, 0.15)]
    >>> [round(float(e.s_m[0]), 2) for e in rodload.estimate_many(shapes, rod, model="dirac")]
    [0.1, 0.15]
    """
    options = _options(
        model, terms, alpha, known_base, tol_m, max_terms, keep_out_m, steps, known_tip,
        roughness_tau, sparsity, prune_z, probe, noise_sd_m, at_discs, fit_tension, direction,
        max_force_n,
    )
    arrays = [_points(p, f"points[{i}]") for i, p in enumerate(points)]
    arcs = None if s_m is None else [_arc(a) for a in s_m]
    results = _native.estimate_many(arrays, as_scenario(rod), options, arcs)
    return [Estimate(text, notes, library_s, lean) for text, lean, notes, library_s in results]


class TrackedFrame(_JsonResult):
    """One frame of a :class:`Tracker`: the content of the JSON line ``rodload track`` prints.

    Attributes hold the loads as numpy arrays (SI units); :meth:`to_dict` is the JSON line,
    equal to the CLI's for the same frames (``elapsed_s`` aside); ``frame["key"]`` reads one
    of its keys. Parsed on first use.
    """

    __slots__ = ()

    @property
    def frame(self) -> int:
        """The frame's number (``frames.csv``'s ``frame`` column)."""
        n: int = self._doc["frame"]
        return n

    @property
    def start(self) -> str:
        """``"warm"`` (from the last frame's solution), or ``"cold_<reason>"`` (docs/tracking.md)."""
        s: str = self._doc["start"]
        return s

    @property
    def warm(self) -> bool:
        """Whether the frame was fitted warm."""
        return self.start == "warm"

    @property
    def cold_reason(self) -> Optional[str]:
        """Why the frame was estimated cold (``"first"``, ``"inadequate"``, ...); None if warm."""
        s = self.start
        return None if s == "warm" else s[len("cold_"):]

    @property
    def iterations(self) -> int:
        """Levenberg–Marquardt iterations of the frame (a rejected warm attempt's included)."""
        n: int = self._doc["iterations"]
        return n

    @property
    def elapsed_s(self) -> float:
        """Time of the tracker's update [s], as ``rodload track`` measures it."""
        return float(self._doc["elapsed_s"])

    @property
    def adequacy(self) -> Dict[str, Any]:
        """Whether the fit explains the points (``consistent``, RMS over the noise, p-values)."""
        a: Dict[str, Any] = copy.deepcopy(self._doc["adequacy"])
        return a

    @property
    def loads(self) -> List[Dict[str, Any]]:
        """The loads as the JSON line has them (one dict per load)."""
        v: List[Dict[str, Any]] = copy.deepcopy(self._doc["loads"])
        return v

    def _column(self, key: str) -> _Array:
        return np.asarray(
            [float("nan") if x[key] is None else x[key] for x in self._doc["loads"]], dtype=np.float64
        ).reshape(-1)

    @property
    def s_m(self) -> _Array:
        """Arc length of each load [m], (K,)."""
        return self._column("s_m")

    @property
    def s_sd_m(self) -> _Array:
        """Its 1-σ [m], (K,); NaN where not computed."""
        return self._column("s_sd_m")

    @property
    def force_n(self) -> _Array:
        """Each load's force, world frame [N], (K, 3)."""
        return _rows(self._doc["loads"], "force_n", 3)

    @property
    def magnitude_n(self) -> _Array:
        """Its magnitude [N], (K,)."""
        return self._column("magnitude_n")

    @property
    def magnitude_sd_n(self) -> _Array:
        """Its 1-σ [N], (K,); NaN where not computed."""
        return self._column("magnitude_sd_n")

    @property
    def smoothed(self) -> Optional[List[Dict[str, Any]]]:
        """The loads smoothed over time (``Tracker(smooth_location_m=..., smooth_force_n=...)``),
        as the JSON line's ``smoothed`` has them, ordered by arc length; None without
        smoothing and for a frame without point forces."""
        v: Optional[List[Dict[str, Any]]] = copy.deepcopy(self._doc.get("smoothed"))
        return v

    @property
    def base_position_m(self) -> _Array:
        """The fitted clamp's position [m], (3,)."""
        return _vec(self._doc["base"]["position_m"])

    @property
    def base_rotation(self) -> _Array:
        """The fitted clamp's orientation, a rotation matrix (rows), (3, 3)."""
        return _vec(self._doc["base"]["rotation"]).reshape(3, 3)

    @property
    def base_force_n(self) -> _Array:
        """The base force n(0) [N], (3,)."""
        return _vec(self._doc["base"]["force_n"])

    @property
    def base_moment_nm(self) -> _Array:
        """The base moment m(0) [N·m], (3,)."""
        return _vec(self._doc["base"]["moment_nm"])

    def __repr__(self) -> str:
        loads = ", ".join(f"{m:.4g} N at {s * 1e3:.1f} mm" for s, m in zip(self.s_m, self.magnitude_n))
        return (
            f"TrackedFrame(frame={self.frame}, start={self.start!r}, model={self.model!r}, "
            f"loads=[{loads}], iterations={self.iterations})"
        )


class Tracker:
    """The loads of a moving rod, frame by frame (``rodload track``, docs/tracking.md).

    Each :meth:`update` fits the frame **warm**, from the last frame's solution, and falls
    back to a **cold** estimate (``rodload estimate``'s, which re-derives the count and the
    model) when the warm fit fails the tracker's tests. The keywords are the flags of
    ``rodload track``, with its defaults.

    Args:
        rod: the rod, as for :func:`estimate` (a path, a dict, or a :class:`Scenario`).
        model: ``"dirac"`` (sliding point forces), ``"fourier"`` or ``"auto"`` (both at each
            cold frame, the lower BIC).
        terms: point forces or Fourier order; ``None``/``"auto"``: chosen at each cold frame.
        alpha: false-alarm rate of the count test and of the tracker's tests.
        known_base: the clamp pose is known (the file's ``[base]``), not fitted.
        max_terms: most point forces the sequential procedure tries.
        keep_out_m: keep point forces this far from the clamp [m] (default 5 % of L).
        steps: RK4 steps of the fit's forward model (one count for every frame).
        known_tip: treat the file's ``[tip]`` wrench as known.
        max_iterations: iteration budget of a warm fit; one that needs more goes cold.
        cold: estimate every frame from scratch (the reference for warm starts).
        smooth_location_m, smooth_force_n: smooth the point forces over time (a Kalman
            filter under a random-walk prior, docs/tracking.md): the σ of a load's change of
            location [m] and of each force component [N] per frame. Off unless one is given
            (the other is then 0); :attr:`TrackedFrame.smoothed` holds the result.
        smooth_motion: ``"random-walk"`` (each parameter wanders) or ``"constant-velocity"``
            (its rate wanders, and the two σ are of the rates' change per frame).
        noise_sd_m: the sensor's known noise per coordinate [m], as for :func:`estimate`.

    Raises:
        InputError: an invalid option or rod (the CLI's message).

    >>> import rodload
    >>> rod = {"length_m": 0.2, "diameter_m": 1.4e-3,
    ...        "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}
    >>> tracker = rodload.Tracker(rod)
    >>> for s in (0.12, 0.121, 0.122):
    ...     points = rodload.simulate({"rod": rod, "point_load": [{"s_m": s, "force_n": [1.0, 0, 0]}]}).points_m
    ...     f = tracker.update(points)
    ...     print(f.frame, f.start, round(float(f.s_m[0]) * 1e3, 1), round(float(f.magnitude_n[0]), 2))
    0 cold_first 119.4 1.01
    1 warm 120.4 1.01
    2 warm 121.4 1.01
    """

    __slots__ = ("_native", "_next")

    def __init__(
        self,
        rod: ScenarioLike,
        *,
        model: str = "dirac",
        terms: Union[int, str, None] = None,
        alpha: float = 0.01,
        known_base: bool = False,
        max_terms: int = 6,
        keep_out_m: Optional[float] = None,
        steps: int = 100,
        known_tip: bool = False,
        max_iterations: int = 20,
        cold: bool = False,
        smooth_location_m: Optional[float] = None,
        smooth_force_n: Optional[float] = None,
        smooth_motion: str = "random-walk",
        noise_sd_m: Optional[float] = None,
    ) -> None:
        self._native = _native.Tracker(
            as_scenario(rod),
            model=str(model),
            terms=_terms(terms),
            alpha=_float("alpha", alpha),
            max_terms=_count("max_terms", max_terms),
            known_base=bool(known_base),
            known_tip=bool(known_tip),
            keep_out_m=_maybe_float("keep_out_m", keep_out_m),
            steps=_count("steps", steps),
            max_iterations=_count("max_iterations", max_iterations),
            cold=bool(cold),
            smooth_location_m=_maybe_float("smooth_location_m", smooth_location_m),
            smooth_force_n=_maybe_float("smooth_force_n", smooth_force_n),
            smooth_motion=str(smooth_motion),
            noise_sd_m=_maybe_float("noise_sd_m", noise_sd_m),
        )
        self._next = 0

    def update(
        self, points: npt.ArrayLike, *, frame: Optional[int] = None, s_m: Optional[npt.ArrayLike] = None
    ) -> TrackedFrame:
        """Estimate the loads of the next frame's points.

        Args:
            points: (N, 3) array of points [m], world frame, from the clamp to the tip.
            s_m: (N,) their measured arc lengths from the clamp [m] (frames.csv's optional
                ``s_m`` column), as for :func:`estimate`: a frame may cover part of the rod.
            frame: the frame's number in the result (``frames.csv``'s ``frame``); default one
                more than the last call's, from 0 (a refused frame takes its number too, as a
                file's numbering counts it).

        Returns:
            A :class:`TrackedFrame`: ``start`` says whether it was fitted warm.

        Raises:
            InputError: bad points (shape, NaN, too few, tip first: the CLI's messages);
                the tracker is left as it was, and the next frame starts from the last good one.
            RodloadError: the fit failed; the tracker is left as it was.

        The GIL is released during the fit.
        """
        n = self._next if frame is None else _count("frame", frame)
        self._next = n + 1
        text, library_s = self._native.update(_points(points), n, _arc(s_m))
        return TrackedFrame(text, library_s)

    def reset(self) -> None:
        """Forget the last solution: the next frame is estimated cold (``cold_first``)."""
        self._native.reset()

    def __repr__(self) -> str:
        return f"Tracker(next_frame={self._next})"


class Truth:
    """A solved scenario (``rodload simulate``): the shape, the observed points, the contacts
    and their forces. :meth:`to_dict` is ``truth.json``."""

    __slots__ = (
        "_doc",
        "warnings",
        "s_m",
        "position_m",
        "internal_force_n",
        "internal_moment_nm",
        "quaternion",
        "points_m",
        "points_true_m",
        "points_true_s_m",
        "points_nominal_s_m",
        "outlier",
    )

    def __init__(
        self,
        text: str,
        shape: _Array,
        points: _Array,
        behind: _Array,
        outlier: Sequence[bool],
        warnings: Sequence[str],
    ) -> None:
        self._doc: Dict[str, Any] = json.loads(text)
        #: Pegs that touch nothing, and the like (the CLI prints them as warnings).
        self.warnings: List[str] = list(warnings)
        #: Arc lengths of the sampled shape [m], (M,) (``[solver] output_points``).
        self.s_m: _Array = shape[:, 0]
        #: Centreline p(s) [m], (M, 3).
        self.position_m: _Array = shape[:, 1:4]
        #: Internal force n(s), world frame [N], (M, 3) (left limits at point loads).
        self.internal_force_n: _Array = shape[:, 4:7]
        #: Internal moment m(s), world frame [N·m], (M, 3).
        self.internal_moment_nm: _Array = shape[:, 7:10]
        #: Material frame R(s) as unit quaternions (w, x, y, z), (M, 4).
        self.quaternion: _Array = shape[:, 10:14]
        #: The observed points d_i [m], (N, 3), clamp to tip: the input of :func:`estimate`.
        self.points_m: _Array = points
        #: The noise-free points behind them [m], (N, 3).
        self.points_true_m: _Array = behind[:, 2:5]
        #: Their true arc lengths s_i [m], (N,).
        self.points_true_s_m: _Array = behind[:, 1]
        #: Their nominal arc lengths s_i* [m], (N,).
        self.points_nominal_s_m: _Array = behind[:, 0]
        #: Which points are outliers, (N,) bool.
        self.outlier: npt.NDArray[np.bool_] = np.asarray(outlier, dtype=bool)

    @property
    def name(self) -> str:
        """The scenario's name."""
        n: str = self._doc["scenario"]
        return n

    @property
    def loads(self) -> List[Dict[str, Any]]:
        """Every load acting (point loads, contact forces, the tip wrench), as in truth.json."""
        v: List[Dict[str, Any]] = copy.deepcopy(self._doc["loads"])
        return v

    @property
    def contacts(self) -> List[Dict[str, Any]]:
        """The peg contacts: peg, s_m, position_m, force_n, magnitude_n, gap_m, ..."""
        v: List[Dict[str, Any]] = copy.deepcopy(self._doc["contacts"])
        return v

    @property
    def contact_s_m(self) -> _Array:
        """Arc length of each contact [m], (C,)."""
        return _rows(self._doc["contacts"], "s_m", 1).reshape(-1)

    @property
    def contact_force_n(self) -> _Array:
        """Force of each contact on the rod, world frame [N], (C, 3)."""
        return _rows(self._doc["contacts"], "force_n", 3)

    @property
    def base_force_n(self) -> _Array:
        """The true base force n(0) [N], (3,)."""
        return _vec(self._doc["base"]["force_n"])

    def to_dict(self) -> Dict[str, Any]:
        """``truth.json`` of ``rodload simulate`` as a dict (a copy)."""
        return copy.deepcopy(self._doc)

    def __getitem__(self, key: str) -> Any:
        return copy.deepcopy(self._doc[key])

    def __repr__(self) -> str:
        return (
            f"Truth(name={self.name!r}, points={len(self.points_m)}, contacts={len(self._doc['contacts'])}, "
            f"base_force_n={self.base_force_n.tolist()})"
        )


def simulate(scenario: ScenarioLike, *, frame: Optional[int] = None) -> Truth:
    """Solve a scenario (peg contact included) and observe it (``rodload simulate``).

    Args:
        scenario: a scenario TOML path, a dict of its tables, or a :class:`Scenario`.
        frame: frame k of a scenario with ``[motion]``, as ``rodload simulate`` writes it to
            frames.csv (the motion at k, fresh noise: the observation seed + k). None: the
            scenario as it stands (frame 0's pegs and loads, its own seed).

    Raises:
        InputError: the scenario is invalid (the message names the key, the value, the fix).
        RodloadError: the solve failed.

    >>> import rodload
    >>> rod = {"length_m": 0.2, "diameter_m": 1.4e-3,
    ...        "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}
    >>> truth = rodload.simulate({"rod": rod, "point_load": [{"s_m": 0.2, "force_n": [0.1, 0, 0]}]})
    >>> truth.points_m.shape, round(float(truth.base_force_n[0]), 3)
    ((98, 3), 0.1)
    """
    k = None if frame is None else _count("frame", frame)
    text, shape, points, behind, outlier, warnings = _native.simulate(as_scenario(scenario), k)
    return Truth(text, shape, points, behind, outlier, warnings)


def simulate_frames(scenario: ScenarioLike) -> List[Truth]:
    """Every frame of a scenario with ``[motion]`` (``rodload simulate``'s frames.csv and
    frames_truth.csv): ``simulate(scenario, frame=k)`` for k = 0, 1, ….

    Raises:
        InputError: the scenario has no ``[motion]``, or is invalid.
        RodloadError: a frame's solve failed.

    >>> import rodload
    >>> rod = {"length_m": 0.2, "diameter_m": 1.4e-3,
    ...        "youngs_modulus_pa": 207e9, "shear_modulus_pa": 79e9}
    >>> sliding = {"rod": rod, "point_load": [{"s_m": 0.10, "force_n": [0.5, 0, 0]}],
    ...            "motion": {"frames": 3, "point_load": [{"point_load": 0, "to_s_m": 0.12}]}}
    >>> frames = rodload.simulate_frames(sliding)
    >>> [round(f.loads[0]["s_m"], 3) for f in frames], frames[0].points_m.shape
    ([0.1, 0.11, 0.12], (98, 3))
    """
    sc = as_scenario(scenario)
    # Without [motion], frame 0 raises the native InputError.
    return [simulate(sc, frame=k) for k in range(sc.frames or 1)]


_ImageLike = Union[npt.ArrayLike, str, "os.PathLike[str]"]
_PathLike = Union[str, "os.PathLike[str]"]


def _image(image: _ImageLike) -> Any:
    if isinstance(image, (str, os.PathLike)):
        return os.fspath(image)
    img = np.ascontiguousarray(image)
    if img.dtype != np.uint8 or img.ndim != 3:
        raise InputError(f"image: an array of shape {img.shape} and dtype {img.dtype}; expected (H, W, 3) uint8 RGB")
    return img


@overload
def extract(
    image: Union[_ImageLike, Sequence[_ImageLike]],
    camera: Union[_PathLike, Sequence[_PathLike]],
    rod: ScenarioLike,
    *,
    method: str = ...,
    with_arc_lengths: Literal[False] = ...,
) -> _Array: ...
@overload
def extract(
    image: Union[_ImageLike, Sequence[_ImageLike]],
    camera: Union[_PathLike, Sequence[_PathLike]],
    rod: ScenarioLike,
    *,
    method: str = ...,
    with_arc_lengths: Literal[True],
) -> Tuple[_Array, _Array]: ...
def extract(
    image: Union[_ImageLike, Sequence[_ImageLike]],
    camera: Union[_PathLike, Sequence[_PathLike]],
    rod: ScenarioLike,
    *,
    method: str = "normal",
    with_arc_lengths: bool = False,
) -> Union[_Array, Tuple[_Array, _Array]]:
    """The rod's points in a photograph, or in two views of it (``rodload extract``).

    Args:
        image: an (H, W, 3) uint8 RGB array, or the path of a PNG or JPEG; or a list of two
            of them (two views, triangulated: the 3D centreline).
        camera: the camera file (TOML, docs/camera.md); a list of two for two views.
        rod: the rod (length, diameter, clamp): as for :func:`estimate`.
        method: ``"normal"`` (sub-pixel centres, the default) or ``"window"`` (the paper's
            sliding window; one view).
        with_arc_lengths: also return each point's arc length from the clamp [m] (the
            ``s_m`` column `rodload extract` writes; give it to :func:`estimate` as ``s_m``).

    Returns:
        The (N, 3) points [m], world frame, clamp to tip: the input of :func:`estimate`; with
        ``with_arc_lengths``, the points and their (N,) arc lengths.
    """
    views: List[_ImageLike] = list(image) if isinstance(image, (list, tuple)) else [cast(_ImageLike, image)]
    cams: List[_PathLike] = list(camera) if isinstance(camera, (list, tuple)) else [cast(_PathLike, camera)]
    points, arc = _native.extract([_image(v) for v in views], [os.fspath(c) for c in cams], as_scenario(rod), method)
    return (points, arc) if with_arc_lengths else points
