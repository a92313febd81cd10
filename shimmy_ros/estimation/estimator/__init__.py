"""Streaming estimate of a noisy oscillation in one scalar channel (caster angle, caster rate...).

Feed samples with :meth:`OscillationEstimator.update` (one) or :meth:`~OscillationEstimator.update_block`
(arrays). Stamps are integer nanoseconds (a ROS ``builtin_interfaces/Time`` is ``sec * 10**9 +
nanosec``; :func:`seconds_to_ns` converts float seconds). Each call returns the latest
:class:`Estimate`: dominant frequency, amplitude, envelope growth rate (with its standard deviation)
and damping ratio; a second mode when the motion is quasi-periodic; the amplitude of the last cycle;
a band-limited sliding RMS; and a validity flag for each. Samples are buffered and the estimate is
refreshed every ``refit_interval_s`` of stamps, so one sample costs a list append.

Methods, and why:

1. **Uniform grid.** Samples are linearly interpolated onto the grid of ``sample_rate_hz``: jitter
   and isolated lost samples cost only the interpolation error. A gap longer than ``max_gap_s``
   restarts the estimate (filters, buffers, periods seen): bridging it would invent a signal.
   Repeated or out-of-order stamps and non-finite values are dropped and counted
   (:class:`EstimatorStats`), never raised.
2. **Causal band-pass kept in filter state**, run per block of new samples at each refit (scipy
   ``lfilter`` per second-order section with carried ``zi``; ``sosfilt``'s per-call cost is ten
   times higher for a few samples). An order-4 Butterworth low-pass an octave above the band
   (its start-up transient dies within a period of the band's top) is the anti-alias filter for a
   block-mean decimation to at least 16 samples per period of ``band_high_hz``; an order-2
   Butterworth high-pass at ``band_low_hz`` follows at the decimated rate, and for the RMS an
   order-4 low-pass at ``band_high_hz``.
3. **Matrix pencil on a sliding window of a few periods** (Hua & Sarkar 1990, :mod:`.pencil`).
   The poles of the last ``window_periods`` periods of the slowest mode give the frequency and the
   growth rate (the damping ratio is ``-Re(s)/|s|`` of ``s = ln(z) * fs``) of up to two modes at
   once, near the Cramer-Rao bound and without a bias from white noise, where an AR model fitted
   by RLS is biased by noise and needs a forgetting factor that suits one frequency only, and a
   sliding DFT needs a window of ``1 / delta_f`` to split two modes. The window is block-mean
   decimated to ``points_per_period`` samples per period of its fastest mode, which keeps the
   bound (averaging raises the SNR per sample as it lowers their number) and makes one fit cost
   the same at 0.2 Hz as at 30 Hz. Two spare poles take the filters' transients, the high-pass
   filter's known poles join them while its transient lasts, and spare poles that split a mode
   (closer than the window resolves) cost the subspace a dimension pair. Amplitudes are refitted
   by least squares on the chosen modes and transients alone (the pencil's own are noisier),
   divided by the filter chain's response at each mode's complex frequency (exact for growing
   and decaying modes too), and given at the window's end. A mode whose growth rate is not
   significant (Student's t at 99.9 %) is refitted as steady, with its frequency refined to the
   least-squares (maximum-likelihood) value: otherwise the rate's noise, carried over half a
   window, would make a steady amplitude 1.5 times noisier than the bound.
4. **Search for modes** when none is tracked, and every few refits while some are: peaks of
   Hann-windowed spectra of buffer segments a factor 4 apart in length, each looking for peaks
   with 2 to 8 periods in it (the short segments find an oscillation that has only just grown,
   the long ones a weak but old one, and a swept frequency's past does not come back). The
   window then follows the modes found.
5. **Quadrature envelope**: the cycle amplitude is the in-phase/quadrature least-squares amplitude
   at the dominant frequency over the last period (what on-board detectors compare per cycle).
6. **Sliding RMS** of the band-passed signal over ``rms_window_s`` (the EN 14363 / UIC 518
   running-stability quantity when the band is ``f0 +- 2 Hz``).
7. **Restart on a kick or a stop**: the RMS over half a period of the mode rising fourfold (a
   kick, :meth:`~OscillationEstimator._onset`) or, for a lone tracked mode, falling fourfold
   (:mod:`.change_detection`: a damper or a stick phase catching the wheel) is more than any mode
   within ``max_damping_ratio`` does in half a period; the fit window and the periods seen
   restart there, since any exponential model fits a window reaching back across it as growth
   (a kick) or as the old amplitude slowly decaying (0.056 rad read for 6e-6 rad, six seconds
   after a damper stopped a 0.2 rad cycle).

Validity: a mode is valid when it lies in the band, is damped less than ``max_damping_ratio``,
has an amplitude of at least ``noise_floor`` and a detection SNR (matched filter: twice its energy
in the window over the noise density, white input noise assumed; the density comes from the fit's
residual) of at least ``detection_snr_db``, has at least 1.5 periods in the window,
``min_periods`` of it have been seen since the (re)start, the band-passed signal can hold it (at
most 4/pi, a square wave's fundamental, times its largest |sample| over the mode's last period,
allowing for growth and for what a second mode cancels there; a fit with a mode it cannot hold
leaves the modes tracked as they were), and no in-band pole too damped or growing too fast to
oscillate is larger at the window's end (then that is the motion: a kick's onset, or what a
damper leaves of a stopped cycle). The growth rate's standard deviation is
the Cramer-Rao value ``sqrt(6 / snr) / window`` times the pencil's measured scatter over it (2).
Frequency and growth rate are window averages that refer to ``reference_ns`` (the window's centre
less the filters' group delay: a swept frequency lags by about half a window); amplitudes and the
RMS refer to ``stamp_ns``, the newest sample in.

Cost: about 1 ms of one core per refit (measured on a shared 2-core machine), so 2 % of a core at
the default 20 refits per second, nearly whatever the sample rate; ``refit_interval_s`` trades it
against the update rate. Matrices stay small (a Gram matrix of at most 25 x 25) because OpenBLAS threads
larger LAPACK calls, which on a loaded machine made one 33 x 33 eigendecomposition take 15 ms
instead of 0.2 ms; a node should run with ``OPENBLAS_NUM_THREADS=1`` all the same.

Modules: ``settings`` (:class:`EstimatorSettings`, the :class:`Estimate` and :class:`EstimatorStats`
records, :func:`seconds_to_ns`), ``resampling`` (method 1, and the filtering of each block),
``filters`` (2: the filter chain's sections, responses and block means), ``search`` (4: the
spectral search for modes), ``modes`` (3: the fit window, the pencil's modes and their validity),
``refit`` (3: the least-squares amplitudes, SNR and steady-mode frequency), ``cycle`` (5: the cycle
amplitude), ``restarts`` (7: kicks and stops), ``core`` (:class:`OscillationEstimator`, tying them,
and the sliding RMS of 6).
"""

from shimmy_ros.estimation.estimator.core import OscillationEstimator
from shimmy_ros.estimation.estimator.settings import (
    Estimate,
    EstimatorSettings,
    EstimatorStats,
    seconds_to_ns,
)

__all__ = ["Estimate", "EstimatorSettings", "EstimatorStats", "OscillationEstimator", "seconds_to_ns"]
