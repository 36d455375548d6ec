"""Learning the real rotor from measurements: identification, rational fits, calibration.

* :mod:`~mesg.ident.parameters` — the physical parameters a fit may free (Je, C, H,
  lambda, Kn, the gains, the computation delay), their names, bounds and transforms.
* :mod:`~mesg.ident.experiments` — a measured FRF with the exact model of the test that
  produced it (configuration, paths, the digital loop with its known DSP).
* :mod:`~mesg.ident.greybox` — weighted complex least squares over several experiments
  at once: starts from the data, intervals from the Jacobian, identifiability named.
* :mod:`~mesg.ident.rational` — a stable rational model of any measured path (vector
  fitting), with automatic order selection.
* :mod:`~mesg.ident.vibration` — residual cross-coupling and misalignment from
  angular-vibration-table runs.
"""
