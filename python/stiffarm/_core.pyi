"""Type stubs of the Rust extension (private; use the `stiffarm` package)."""

from typing import Tuple

import numpy as np

CORE_VERSION: str

class ArmCore:
    def __init__(self, n_springs: int, rest_length: list[float], spring_radius: list[float],
                 plate_radius: list[float]) -> None: ...
    @property
    def n_segments(self) -> int: ...
    @property
    def n_springs(self) -> int: ...
    def forward(self, stiffness: np.ndarray, tendon_length: np.ndarray, lengths: str,
                workspace: str) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                         np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...
    def frames(self, stiffness: np.ndarray, tendon_length: np.ndarray, lengths: str,
               workspace: str) -> np.ndarray: ...
    def equilibrium_matrices(self, stiffness: np.ndarray, tendon_length: np.ndarray,
                             lengths: str) -> Tuple[np.ndarray, np.ndarray]: ...
