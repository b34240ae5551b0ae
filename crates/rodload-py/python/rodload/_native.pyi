# Stubs of the extension module rodload._native (crates/rodload-py/src/lib.rs).
from typing import List, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = ["Scenario", "Options", "Tracker", "estimate", "estimate_many", "simulate", "extract", "bench_library", "__version__"]
__version__: str

@final
class Scenario:
    """A validated scenario (a rod file is a scenario)."""

    @staticmethod
    def from_path(path: str) -> Scenario: ...
    @staticmethod
    def from_json(text: str, label: str = "<dict>") -> Scenario: ...
    @property
    def name(self) -> str: ...
    @property
    def length_m(self) -> float: ...
    @property
    def frames(self) -> Optional[int]: ...
    @property
    def source(self) -> str: ...

@final
class Options:
    def __new__(
        cls,
        model: str = "auto",
        terms: Optional[int] = None,
        tol_m: Optional[float] = None,
        alpha: float = 0.01,
        known_base: bool = False,
        max_terms: int = 6,
        keep_out_m: Optional[float] = None,
        steps: Optional[int] = None,
        known_tip: bool = False,
        roughness_tau: Optional[float] = None,
        sparsity: Optional[float] = None,
        prune_z: Optional[float] = None,
        probe: bool = False,
        noise_sd_m: Optional[float] = None,
        at_discs: bool = False,
        fit_tension: bool = False,
        direction: Optional[Sequence[float]] = None,
        max_force_n: Optional[float] = None,
    ) -> Options: ...

@final
class Tracker:
    def __new__(
        cls,
        scenario: Scenario,
        model: str = "dirac",
        terms: Optional[int] = None,
        alpha: float = 0.01,
        max_terms: int = 6,
        known_base: bool = False,
        known_tip: bool = False,
        keep_out_m: Optional[float] = None,
        steps: int = 100,
        max_iterations: int = 20,
        cold: bool = False,
        smooth_location_m: Optional[float] = None,
        smooth_force_n: Optional[float] = None,
        smooth_motion: str = "random-walk",
        noise_sd_m: Optional[float] = None,
    ) -> Tracker: ...
    def update(
        self, points: npt.NDArray[np.float64], frame: int, s_m: Optional[npt.NDArray[np.float64]] = None
    ) -> Tuple[str, float]: ...
    def reset(self) -> None: ...

def estimate(
    points: npt.NDArray[np.float64],
    scenario: Scenario,
    options: Options,
    s_m: Optional[npt.NDArray[np.float64]] = None,
) -> Tuple[str, str, List[str], float]: ...
def estimate_many(
    points: Sequence[npt.NDArray[np.float64]],
    scenario: Scenario,
    options: Options,
    s_m: Optional[Sequence[Optional[npt.NDArray[np.float64]]]] = None,
) -> List[Tuple[str, str, List[str], float]]: ...
def bench_library(
    points: npt.NDArray[np.float64], scenario: Scenario, options: Options, repeats: int
) -> Tuple[List[float], List[float]]: ...
def simulate(
    scenario: Scenario,
    frame: Optional[int] = None,
) -> Tuple[
    str,
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    List[bool],
    List[str],
]: ...
def extract(
    images: Sequence[Union[str, npt.NDArray[np.uint8]]],
    cameras: Sequence[str],
    scenario: Scenario,
    method: str,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
