"""Parameters of the attitude filter (one PyTree; see :mod:`acs_jax.params`).

Noise figures are *densities*, so the filter behaves the same at any sample rate:
a process noise density ``σ`` adds ``σ² dt`` of variance per step, and a measurement
noise density ``σ`` gives the per-sample measurement variance ``R = σ² / dt``.

Defaults: untuned, but not blind. ``acc_noise``, ``acc_lp_earth_hz`` and
``acc_lp_earth_damping`` come from a 27-point ``acs-jax sweep`` on the 21 BROAD trials (9D
total RMSE; the chosen point is a round value next to the grid's best), the others from a
coarse manual scan of a handful of values on BROAD. ``configs/tuned_broad*.toml`` are the
gradient-tuned sets.
"""

from __future__ import annotations

from acs_jax.params import ParamSet, ParamValue, Spec

__all__ = ["FilterParams", "FILTER_SPECS"]

FILTER_SPECS = (
    # --- signal chain -----------------------------------------------------------------
    Spec("lp_gyr_hz", "Hz", 1000.0, "gyro first-order low-pass cut-off: lower removes noise but adds lag"),
    Spec("lp_acc_hz", "Hz", 1000.0, "accelerometer low-pass cut-off (body frame): lower smooths vibration, adds lag"),
    Spec("lp_mag_hz", "Hz", 1000.0, "magnetometer low-pass cut-off: lower smooths noise, adds lag"),
    Spec("gravity", "m/s^2", 9.81, "local gravity magnitude: the accelerometer norm at rest"),
    # --- coarse alignment ---------------------------------------------------------------
    Spec("align_settle_s", "s", 0.0, "start-up settling time discarded before alignment (paper: 140 samples at 50 Hz = 2.8 s)", kind="real"),
    Spec("align_avg_s", "s", 0.2, "static period averaged for coarse alignment (paper: 10 samples at 50 Hz = 0.2 s): longer averages noise, needs longer rest"),
    # --- roll/pitch Kalman filter -------------------------------------------------------
    Spec("gyr_noise", "rad/s/sqrt(Hz)", 0.004, "gyro noise density driving tilt and heading process noise: higher trusts the gyro less"),
    Spec("acc_noise", "rad*sqrt(s)", 5e-5, "accelerometer tilt measurement noise density: higher trusts gravity less (slower tilt correction)"),
    Spec("acc_lp_earth_hz", "Hz", 0.075, "low-pass of the specific force in the earth frame before the tilt update: lower rejects motion acceleration, slows correction"),
    Spec("acc_lp_earth_damping", "-", 0.4, "damping ratio of the 2nd-order earth-frame low-pass: lower passes slow tilt changes faster but rings (0.707: Butterworth)"),
    Spec("acc_gate_threshold", "m/s^2", 1.0, "| |f| - g | above which R of the tilt update rises: lower rejects more external acceleration"),
    Spec("acc_gate_sharpness", "1/(m/s^2)", 4.0, "sharpness of the R rise around the threshold: higher is closer to a hard switch"),
    Spec("acc_gate_gain", "-", 3.0, "factor by which R of the tilt update rises beyond the threshold"),
    # --- yaw Kalman filter --------------------------------------------------------------
    Spec("mag_noise", "rad*sqrt(s)", 0.04, "magnetometer heading measurement noise density: higher trusts the compass less"),
    Spec("mag_norm_threshold", "-", 0.1, "relative field-norm deviation from the reference above which R of the heading update rises"),
    Spec("mag_norm_sharpness", "-", 40.0, "sharpness of the R rise on the norm deviation"),
    Spec("mag_dip_threshold", "-", 0.08, "deviation of sin(dip angle) from the reference above which R of the heading update rises"),
    Spec("mag_dip_sharpness", "-", 60.0, "sharpness of the R rise on the dip deviation"),
    Spec("mag_gate_gain", "-", 10.0, "factor by which R of the heading update rises in a magnetic disturbance"),
    Spec("mag_ref_tau", "s", 100.0, "time constant with which the reference field norm and dip follow undisturbed readings"),
    Spec("mag_innov_threshold", "rad", 0.3, "heading innovation (beyond 3 sigma of the heading estimate) above which R of the heading update rises: lower rejects more field-direction disturbances, but follows the compass less after gyro drift"),
    Spec("mag_innov_sharpness", "1/rad", 20.0, "sharpness of the R rise on the heading innovation"),
    Spec("mag_new_time", "s", 20.0, "a disturbed field that stays steady (norm and dip constant) this long is accepted as the new reference: shorter recovers sooner from a changed surrounding, longer rejects slow disturbances for longer"),
    Spec("mag_cand_tau", "s", 2.0, "time constant of the candidate field (norm, dip) whose steadiness the new-field timer tests"),
    # --- gyro bias ----------------------------------------------------------------------
    Spec("bias_noise", "rad/s/sqrt(s)", 1e-4, "gyro bias random walk: higher lets the bias estimate move faster"),
    Spec("bias_rest_noise", "rad/s*sqrt(s)", 0.01, "gyro noise density seen by the rest-phase bias update: lower learns bias faster at rest"),
    Spec("rest_gyr_threshold", "rad/s", 0.05, "angular-rate norm below which the sensor counts as at rest (bias update)"),
    Spec("rest_acc_threshold", "m/s^2", 0.3, "| |f| - g | below which the sensor counts as at rest (bias update)"),
    Spec("rest_hold", "-", 0.0, "fraction of the gyro rate left unintegrated at rest (clipped to [0, 1]; 0 off): 1 holds the attitude while the sensor rests, so gyro noise does not move it; the accelerometer and compass corrections still do", kind="real"),
    Spec("bias_motion_gain", "1/s^2", 1e-4, "integral gain from tilt/heading innovations to the bias during motion"),
    # --- initial uncertainty ------------------------------------------------------------
    Spec("init_tilt_std", "rad", 0.05, "tilt standard deviation right after coarse alignment"),
    Spec("init_yaw_std", "rad", 0.2, "heading standard deviation right after coarse alignment"),
    Spec("init_bias_std", "rad/s", 0.01, "gyro bias standard deviation at start-up, the prior of the bias estimate from the static alignment window: raise it to the unit's turn-on bias spread (uncalibrated MEMS: 0.02-0.1 rad/s) so that window's mean is taken in full"),
)


class FilterParams(ParamSet):
    """All tunable constants of the attitude filter, one field each (units and trade-offs
    in ``FILTER_SPECS``). Stored as :class:`~acs_jax.params.Param` (raw, unconstrained);
    :meth:`unwrap` gives the constrained values the filter reads. The structural settings
    (correction schedule, 6/9-axis, dtype) are in :class:`acs_jax.filter.config.FilterConfig`."""

    SPECS = FILTER_SPECS
    SECTION = "filter"

    lp_gyr_hz: ParamValue
    lp_acc_hz: ParamValue
    lp_mag_hz: ParamValue
    gravity: ParamValue
    align_settle_s: ParamValue
    align_avg_s: ParamValue
    gyr_noise: ParamValue
    acc_noise: ParamValue
    acc_lp_earth_hz: ParamValue
    acc_lp_earth_damping: ParamValue
    acc_gate_threshold: ParamValue
    acc_gate_sharpness: ParamValue
    acc_gate_gain: ParamValue
    mag_noise: ParamValue
    mag_norm_threshold: ParamValue
    mag_norm_sharpness: ParamValue
    mag_dip_threshold: ParamValue
    mag_dip_sharpness: ParamValue
    mag_gate_gain: ParamValue
    mag_ref_tau: ParamValue
    mag_innov_threshold: ParamValue
    mag_innov_sharpness: ParamValue
    mag_new_time: ParamValue
    mag_cand_tau: ParamValue
    bias_noise: ParamValue
    bias_rest_noise: ParamValue
    rest_gyr_threshold: ParamValue
    rest_acc_threshold: ParamValue
    rest_hold: ParamValue
    bias_motion_gain: ParamValue
    init_tilt_std: ParamValue
    init_yaw_std: ParamValue
    init_bias_std: ParamValue
