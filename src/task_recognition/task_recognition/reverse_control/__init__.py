"""Reverse control: recognise the set of tasks that produced an observed motion (paper Sec. IV, Alg. 1).

Two selection methods share the same ingredients — per-sample Jacobians of the whole pool, projection of the
motion into the null space of the tasks found (eq. 4), behaviour fitting with the exponential model (eq. 8):
``paper`` (Alg. 1 as published, :mod:`.paper`) and ``robust`` (the default, :mod:`.robust`: selection by the
motion each task explains). The termination threshold ε is estimated from the data (:mod:`.noise_floor`);
``RecognitionOptions.epsilon`` overrides it.

One module per job; :func:`recognize` = prepare → select → report (:mod:`.pipeline`):

=================  ==========================================================================================
``behaviour``      the exponential behaviour model and its fit (eq. 8)
``row_space``      row spaces of stacked Jacobians, motion left in their null space (eq. 3–4)
``factorisation``  one factorisation of a set's stacked rows per sample: its prefixes and removals (eq. 4)
``kinematics``     the pool's Jacobians and camera placements along the motion (pinocchio)
``gaze_point``     the point a gaze task looks at: estimated from the image trajectory, refined on a row space
``candidates``     the pool tasks as the selection sees them (Jacobians, own-space velocities, noise levels)
``noise_floor``    the termination threshold ε and the significance of a contribution
``problem``        what both selections work on: motion, kinematics, noise floor, memoised row spaces
``robust``         the robust selection: forward by explained motion, pruning, substitution
``paper``          Alg. 1: argmin of the normalised residue on the coupling-compensated motion (eq. 9)
``report``         fits, targets and residuals of the selected tasks on every sample
``pipeline``       :class:`RecognitionOptions` and :func:`recognize`
=================  ==========================================================================================
"""

from .pipeline import RecognitionOptions, recognize

__all__ = ["RecognitionOptions", "recognize"]
