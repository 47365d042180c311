"""The ChArUco board used for hand-eye calibration (OpenCV's aruco module): its layout, and its pose
in a camera image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.io.recording import Intrinsics


@dataclass(frozen=True)
class BoardSpec:
    squares: tuple[int, int] = (7, 5)  # columns, rows
    square: float = 0.03  # m
    marker: float = 0.022  # m
    dictionary: str = "DICT_5X5_100"
    legacy: bool = False  # printed by OpenCV < 4.6 (or calib.io): even row counts start the other colour

    @property
    def size(self) -> tuple[float, float]:
        return self.squares[0] * self.square, self.squares[1] * self.square

    def board(self):
        import cv2
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        b = cv2.aruco.CharucoBoard(self.squares, self.square, self.marker, d)
        if self.legacy:
            b.setLegacyPattern(True)
        return b

    def image(self, px_per_m: float = 5000.0) -> np.ndarray:
        """The printable board, (H, W) uint8; one pixel per 0.2 mm by default."""
        w, h = self.size
        return self.board().generateImage((int(round(w * px_per_m)), int(round(h * px_per_m))), marginSize=0)


def board_pose(color: np.ndarray, intr: Intrinsics, spec: BoardSpec, min_corners: int = 8) -> np.ndarray | None:
    """T_camera_board from the detected ChArUco corners (solvePnP), or None when too few are seen.
    Board frame: OpenCV's (origin at the board's top-left corner as printed, x along the columns,
    y down the rows, z into the board)."""
    import cv2
    board = spec.board()
    gray = cv2.cvtColor(color, cv2.COLOR_RGB2GRAY)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    if ids is None or len(ids) < min_corners:
        return None
    obj, img = board.matchImagePoints(corners, ids)
    ok, rvec, tvec = cv2.solvePnP(obj, img, intr.K, np.asarray(intr.D, float), flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T
