"""Sensor calibration: the error model and its correction, and the fits that estimate it.

Fits (each returns a :class:`FitResult`): :func:`six_position`, :func:`multipose_acc`
(accelerometer, eq. 1); :func:`rate_table`, :func:`full_turns`, :func:`multipose_gyr`
(gyro, eq. 2); :func:`fit_temperature`; :func:`ellipsoid_fit` (magnetometer); sessions
:func:`ferraris`, :func:`multipose` (static poses: :func:`find_poses`, the coverage report :func:`pose_report`).
Files: :func:`save_calibration`, :func:`load_calibration` / :func:`read_calibration` (matrices checked on
load: :func:`check_matrices`).
"""

from acs_jax.calibration.accel import multipose_acc, six_position
from acs_jax.calibration.errors import CalibrationError
from acs_jax.calibration.gyro import full_turns, multipose_gyr, rate_table
from acs_jax.calibration.io import check_matrices, load_calibration, read_calibration, save_calibration
from acs_jax.calibration.magnetometer import dip_angle, ellipsoid_fit
from acs_jax.calibration.model import Calibration, Correction, correct, correct_acc, correct_gyr, correct_mag, prepare
from acs_jax.calibration.result import FitResult
from acs_jax.calibration.session import ferraris, multipose
from acs_jax.calibration.static import coverage, detect_static, find_poses, pose_report, require_coverage
from acs_jax.calibration.temperature import fit_temperature

__all__ = ["Calibration", "Correction", "prepare", "correct", "correct_acc", "correct_gyr", "correct_mag",
           "CalibrationError", "FitResult", "six_position", "multipose_acc", "rate_table", "full_turns", "multipose_gyr",
           "fit_temperature", "ellipsoid_fit", "dip_angle", "ferraris", "multipose", "detect_static", "coverage",
           "require_coverage", "find_poses", "pose_report", "save_calibration", "load_calibration", "read_calibration",
           "check_matrices"]
