"""Read and write vibration recordings: CSV/TSV, Parquet, WAV, MATLAB, NumPy, TDMS and UFF 58.

This is the edge where real measurements enter the toolkit. Every reader returns a
:class:`Recording`: float64 acceleration [m/s^2] per channel, an explicit sampling rate
[Hz], an optional tachometer signal and the warnings raised on the way. Every problem
with a file is a :class:`RecordingError` (a ``ValueError``) whose one-line message
starts with the file path; no library traceback escapes.

Conventions
-----------
- Any file may be gzip-compressed (suffix ``.gz`` or gzip magic bytes); it is
  decompressed as a stream. Memory is bounded: a file above :data:`MAX_BYTES`
  (decompressed), a gzip stream expanding more than :data:`MAX_GZIP_RATIO` times and a
  recording of more than :data:`MAX_SAMPLES` samples are refused (``max_bytes=``,
  ``max_samples=``); text tables are parsed in chunks, never held whole as text.
- Column names are *cleaned* by removing all whitespace: the centrifugal-pump files'
  ``Time``, ``ch 0`` ... ``ch 4`` become ``Time``, ``ch0`` ... ``ch4``. Names given in
  ``channel_map`` are cleaned the same way, so ``"ch 0"`` and ``"ch0"`` both work.
  Unnamed columns are ``ch0``, ``ch1``, ...
- Text tables: delimiter sniffed (tab, ``;``, ``,``, whitespace; with ``;`` or tab a
  decimal comma is accepted); lines starting with ``%`` or ``#`` are comments; the
  header, optional, is the last line (comment or not) before the first numeric row.
- MAT/NPZ: arrays with one non-singleton dimension ((N,), (N, 1), MATLAB's (1, N)) are
  channels; CWRU names ``X097_DE_time`` become ``DE``; a scalar ``fs``/``Fs``/
  ``sample_rate``/``SampleRate`` gives the rate, ``X097RPM`` goes to ``metadata["rpm"]``.
- A column named like ``time``, ``t``, ``Time [s]``, ``time_ms`` is the time base.
  A column named like ``tacho*``, ``tach``, ``keyphasor``, ``rpm-pulse`` or
  ``once-per-rev`` is the tachometer: returned apart and never unit-converted.
- Sampling rate: from the time column or the file's metadata (WAV header, TDMS
  ``wf_increment``, UFF abscissa increment, a scalar ``fs`` in MAT/NPZ, Parquet
  metadata); otherwise from ``fs=``. A rate derived from a rounded time base (text
  time columns, UFF's 6-digit increment) is snapped to the nearest integer [Hz] when
  within 10 ppm of it.
- Units: ``units=`` applies to every channel and wins over the file's own unit labels
  (a warning says so when they differ); without it, the file's labels are used where it
  has them (TDMS ``unit_string``, UFF ordinate label, the writer's comment/metadata) and
  m/s^2 is assumed elsewhere. A channel labelled with a unit that is not an
  acceleration (e.g. ``Pa``) is dropped with a warning.
- WAV has no channel names: this package's writer stores them, with the unit, in a RIFF
  ``LIST/INFO`` ``ICMT`` chunk (``pumpwear channels=P1_x,P2_x; units=m/s^2``) that the
  reader understands; other WAV files give channels ``ch0``, ``ch1``, ... (map them with
  ``channel_map``). Integer PCM is scaled to full scale [-1, 1) with a warning, since the
  physical scale of the counts is unknown.

Layout
------
One module per format family (:mod:`.text`, :mod:`.parquet`, :mod:`.wav`,
:mod:`.arrays` for MAT and NPZ, :mod:`.tdms`, :mod:`.uff`), the shared parts in
:mod:`.base` (Recording, limits, units, names) and :mod:`.source` (capped, decompressing
streams, magic bytes), the entry points in :mod:`.dispatch`; everything public is
importable from ``features.readers``.
"""

from .base import (
    ACCELERATION_UNITS,
    MAX_BYTES,
    MAX_GZIP_RATIO,
    MAX_SAMPLES,
    Recording,
    RecordingError,
)
from .convert import as_recording
from .dispatch import FORMATS, read_recording, read_recordings, write_recording
from .tachometer import shaft_hz_from_tachometer

__all__ = [
    "ACCELERATION_UNITS",
    "FORMATS",
    "MAX_BYTES",
    "MAX_GZIP_RATIO",
    "MAX_SAMPLES",
    "Recording",
    "RecordingError",
    "as_recording",
    "read_recording",
    "read_recordings",
    "shaft_hz_from_tachometer",
    "write_recording",
]
