"""A 1-D convolutional network on the angle-domain synchronous average, as scikit-learn estimators.

``CNNClassifier`` and ``CNNRegressor`` take the generator's table (one row per
recording: channel columns holding acceleration [m/s^2], ``fs`` [Hz] and
``omega`` [rad/s]) or arrays of ready windows, and follow the scikit-learn API
(``fit``, ``predict``, ``predict_proba``, ``score``, ``classes_``).

Input
-----
*Table* (``input="average"``, the default). Each recording (its ``fs`` [Hz] and
``omega`` [rad/s]) becomes ``averages`` windows: the exact synchronous average
(``features.synchronous_fit``) of each of ``averages`` consecutive parts of it,
sampled at ``samples_per_rev`` angles per revolution (orders below
``samples_per_rev / 2``: with the default 256, the piston orders 7 ... 126), repeated
``revolutions`` times. Noise that is not shaft-synchronous is averaged away before the
network sees anything, and a window of 7 x 256 numbers trains in seconds.
``input="resampled"``: each recording is resampled (``scipy.signal.resample_poly``) to
``samples_per_rev`` samples per revolution (to within 5e-5, see
``resample_revolutions``) and cut into windows of ``revolutions`` whole revolutions.
Either way the network sees the same angle grid whatever the sampling rate or the
speed.

*Array* ``(n, channels, samples)`` or ``(n, samples)`` (one channel): each row is
taken as one window already sampled on a fixed angle grid and used as it is.
This is also what ``sklearn.utils.estimator_checks`` feeds.

Network
-------
Convolutions with circular padding (a window spans whole revolutions, so the
signal is periodic over it) with ReLU and max pooling between them; the last
convolution is linear and each of its output channels is pooled over the angle
to its mean and to the logarithm of its mean square (a learned band energy: wear
changes the piston-order amplitudes by a few percent, which the logarithm turns
into additive shifts, the form that generalised across pump units in tests);
then a linear head. The whole map is invariant to a circular shift of the window,
i.e. to the angle at which a recording started.
There are no batch-statistics layers: a prediction never depends on the other
rows of a batch. Per-channel normalisation (``normalization="channel"``: mean and
standard deviation of each channel over the training windows, learned in ``fit``
and stored) keeps the absolute level of each channel, which carries the wear
signature; ``normalization="window"`` divides each window by its own RMS per
channel first (the scale-free variant, for casings whose absolute level is
unknown). A recording's prediction averages the window probabilities
(classifier) or the window outputs (regressor).

Training
--------
Adam on cross-entropy (classifier) or squared error of the standardised target
(regressor), mini-batches of windows, early stopping on the validation loss of a
held-out part of the recordings: whole units when the table has a ``unit_id``
column with at least two units (windows of one recording, and recordings of one
unit, never straddle the split), else a random (stratified for classifiers) part
of the recordings. The weights of the best validation epoch are kept. Fitting is
seeded by ``random_state`` and runs with ``torch.use_deterministic_algorithms``
without touching torch's global random state, so on the CPU two fits with the
same data and seed give bit-identical networks. ``device="auto"`` uses CUDA when
present.
"""

from __future__ import annotations

from .estimators import CNNClassifier, CNNRegressor
from .windows import is_recording_table, resample_revolutions

__all__ = ["CNNClassifier", "CNNRegressor", "is_recording_table", "resample_revolutions"]
