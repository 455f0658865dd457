"""Post-processing of oscillating time histories: cycles, steady state, frequency, damping,
limit-cycle amplitude and flutter onset.

Pure functions of numpy arrays; no FMI, no files. Signals are 1-D: ``t`` (n,) in s, strictly
increasing, and ``y`` (n,) in any unit (m for a tip deflection, m/s for a tip velocity);
amplitudes come back in the unit of ``y``. Functions that need uniform sampling
(:func:`dominant_frequency`, :func:`fit_damping`) say so and check it; a record on a
non-uniform grid (after step rejection, say) goes through :func:`resample_uniform` first.

Conventions:

- the amplitude of a cycle is half its peak-to-peak excursion;
- the damping ratio of a pole s = -ζω_n + iω_d is ζ = -Re(s)/|s|: positive for a decaying
  oscillation, negative for a growing one (toward a limit cycle above flutter);
- frequencies are in Hz; a fitted mode's ``frequency_hz`` is its damped frequency ω_d/2π,
  the one the signal shows.

The modules, each with one job (lowest first: each imports only modules listed before it):

- :mod:`master.signals.prepare`: the checks of every entry point's arguments,
  :class:`PostprocessError`, uniform resampling (:func:`resample_uniform`) and the noise
  level of a record (:func:`noise_level`);
- :mod:`master.signals.spectrum`: the dominant frequency (:func:`dominant_frequency`) and
  the amplitudes of the harmonics of a given frequency (:func:`harmonic_amplitudes`);
- :mod:`master.signals.cycles`: extrema and cycles (:func:`cycle_peaks`), the verdict on
  the end of a record (:func:`steady_state`, the ramp's "hold until steady"), the amplitude
  change per cycle, the amplitude of a limit cycle (:func:`lco_amplitude`) and the growing
  part of a record (:func:`growth_window`);
- :mod:`master.signals.damping`: the matrix-pencil fit of a transient's modes
  (:func:`fit_damping`; Hua & Sarkar, IEEE Trans. ASSP 38, 1990, in its SVD form, Sarkar &
  Pereira, IEEE Antennas Propag. Mag. 37, 1995), the pole that decides stability
  (:func:`critical_pole`), the zero-amplitude growth toward a limit cycle
  (:func:`landau_fit`), whether a growth is linear (:func:`linear_growth`) and whether a
  transient is damped (:func:`damped_response`);
- :mod:`master.signals.onset`: the flutter speed of a ramp from its damping ratios
  (:func:`flutter_onset_from_damping`) or its limit-cycle amplitudes
  (:func:`flutter_onset_from_amplitude`);
- :mod:`master.signals.point`: :func:`speed_point`, which gathers the numbers of one ramp
  speed under the keys of ``aefmu ramp --json``.

Every public name of these modules is re-exported here: ``from master import signals as pp``
then ``pp.cycle_peaks(t, y)``.
"""

from master.signals.prepare import UNIFORM_RTOL, PostprocessError, noise_level, resample_uniform
from master.signals.spectrum import dominant_frequency, harmonic_amplitudes
from master.signals.cycles import (DAMPED, DECAYED, LCO, RIPPLE_FRACTION, SEGMENT_CUTOFF,
                                   TRANSIENT, CyclePeaks, LcoAmplitude, SteadyState,
                                   amplitude_change_per_cycle, cycle_peaks, growth_window,
                                   lco_amplitude, steady_state)
from master.signals.damping import (DampedResponse, DampingFit, LandauFit, Pole,
                                    critical_pole, damped_response, fit_damping, landau_fit,
                                    linear_growth)
from master.signals.onset import (FlutterOnset, flutter_onset_from_amplitude,
                                  flutter_onset_from_damping)
from master.signals.point import speed_point

# private helpers that the signal tests call directly (not part of __all__)
from master.signals.cycles import _confirmed_extrema, _refine  # noqa: F401

__all__ = [
    # prepare
    "UNIFORM_RTOL", "PostprocessError", "noise_level", "resample_uniform",
    # spectrum
    "dominant_frequency", "harmonic_amplitudes",
    # cycles
    "DAMPED", "DECAYED", "LCO", "RIPPLE_FRACTION", "SEGMENT_CUTOFF", "TRANSIENT",
    "CyclePeaks", "LcoAmplitude", "SteadyState", "amplitude_change_per_cycle",
    "cycle_peaks", "growth_window", "lco_amplitude", "steady_state",
    # damping
    "DampedResponse", "DampingFit", "LandauFit", "Pole", "critical_pole",
    "damped_response", "fit_damping", "landau_fit", "linear_growth",
    # onset
    "FlutterOnset", "flutter_onset_from_amplitude", "flutter_onset_from_damping",
    # point
    "speed_point",
]
