"""Synthesis of one recording: the exact steady state at the channels, a sensor, noise, an ADC.

The acceleration at each channel is the Fourier-series steady state of the
model (``simulate.harmonic_amplitudes``) evaluated at the sample times
``t = start_angle / omega + j / fs``, so piston 1 is at shaft angle
``start_angle`` at the first sample. Optional measurement chain:

* accelerometer band limit: a 2-pole Butterworth low-pass applied exactly to
  each harmonic (steady state, no start-up transient);
* additive white Gaussian noise, flat up to fs/2, at a per-recording SNR,
  ``20 log10(clean RMS / noise RMS)`` per channel;
* ADC quantisation to ``adc_bits`` over ``+- adc_full_scale`` (clipped).

Worlds (``simulate.dataset.worlds``): the ``[model]`` structure (``model_system``), a
speed ripple (``rippled_amplitudes``, evaluated per recording by
``ChannelSynth.evaluate_frequencies`` or ``evaluate_at_angle``) and the sensors' gain,
sign and axis (``sensor_chain``), which act on the clean signal before the noise: the
SNR is that of the signal as recorded.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..matrices import SystemMatrices, assemble
from ..parameters import PumpParameters, wear_changes
from ..points import axis_index, channel_acceleration, channel_rows, resolve_point
from ..pressure import ALL_COURSES
from ..ripple import shaft_angle, sideband_response
from ..schema import parse_channel
from ..solve import harmonic_amplitudes, harmonic_basis, harmonic_rms
from .config import GenerateConfig, Grade
from .worlds import sensor_axes, setting


@dataclass(frozen=True)
class Draw:
    """The random choices of one recording (in the order they are drawn)."""

    wear_factor: float
    course: str
    start_angle: float  # [rad]
    snr_db: float
    sweep: tuple[tuple[str, float], ...]  # (element, factor) of other worn elements


def recording_rng(
    seed: int, unit_id: int, op_id: int, grade_index: int, k: int, *, baseline: bool = False
):
    """The generator of one recording: ``SeedSequence(seed, spawn_key=(unit, op, grade, k))``.

    The ``k``-th as-commissioned baseline recording of an operating point has the key
    ``(unit, op, 0, k, 1)``: its own stream, distinct from every graded recording's.
    """
    key = (unit_id, op_id, 0, k, 1) if baseline else (unit_id, op_id, grade_index, k)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def draw_recording(
    cfg: GenerateConfig, rng: np.random.Generator, grade: Grade, *, course: str | None = None
) -> Draw:
    """Wear factor (log-uniform in the grade), course, start angle, SNR, other wear.

    ``course``: the unit's or operating point's course (``plan.fixed_course``); the
    course is drawn all the same (and then ignored), so the other draws do not change.
    """
    factor = math.exp(rng.uniform(math.log(grade.low), math.log(grade.high)))
    drawn = cfg.courses[int(rng.integers(len(cfg.courses)))]
    course = drawn if course is None else course
    start = float(rng.uniform(0.0, 2 * math.pi))
    snrs = cfg.noise.snr_db
    snr = float(snrs[int(rng.integers(len(snrs)))])
    sweep = []
    for sw in cfg.wear.sweep:
        lo, hi = sw.range
        f = math.exp(rng.uniform(math.log(lo), math.log(hi))) if hi > lo else float(lo)
        sweep.append((sw.element, float(f)))
    return Draw(float(factor), course, start, snr, tuple(sweep))


def draw_baseline(
    cfg: GenerateConfig, rng: np.random.Generator, *, course: str | None = None
) -> Draw:
    """An as-commissioned recording: wear factor exactly 1 (every swept element too).

    The course, start angle and SNR are drawn as for any recording (``course`` as in
    ``draw_recording``).
    """
    drawn = cfg.courses[int(rng.integers(len(cfg.courses)))]
    course = drawn if course is None else course
    start = float(rng.uniform(0.0, 2 * math.pi))
    snrs = cfg.noise.snr_db
    snr = float(snrs[int(rng.integers(len(snrs)))])
    sweep = tuple((sw.element, 1.0) for sw in cfg.wear.sweep)
    return Draw(1.0, course, start, snr, sweep)


@dataclass(frozen=True)
class WorldDraw:
    """A recording's draws from its world stream (``world_rng``), made whatever the config.

    ``ripple_phase`` [rad] is ``psi`` of the speed ripple; ``drift`` (C,) [1] the gain
    drift of each channel, ``exp(drift_common_sd z0 + drift_channel_sd z_c)``.
    """

    ripple_phase: float
    drift: np.ndarray


def world_rng(
    seed: int, unit_id: int, op_id: int, grade_index: int, k: int, *, baseline: bool = False
) -> np.random.Generator:
    """The world stream of one recording: its ``recording_rng`` key with a last element 2."""
    key = (unit_id, op_id, 0, k, 1, 2) if baseline else (unit_id, op_id, grade_index, k, 2)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def draw_world(cfg: GenerateConfig, rng: np.random.Generator) -> WorldDraw:
    """Ripple phase ``U(0, 2 pi)``, then ``z0`` and one ``z_c`` per channel, ``N(0, 1)``."""
    phase = float(rng.uniform(0.0, 2 * math.pi))
    z0 = rng.standard_normal()
    z = rng.standard_normal(len(cfg.channels))
    sd0 = float(setting(cfg, "sensors.drift_common_sd"))
    sd = float(setting(cfg, "sensors.drift_channel_sd"))
    return WorldDraw(phase, np.exp(sd0 * z0 + sd * z))


def model_structure(cfg: GenerateConfig) -> dict[str, Any]:
    """``[model]`` as the keywords of ``simulate.assemble``."""
    return {
        "gyroscopic_sign": int(setting(cfg, "model.gyroscopic_sign")),
        "equations": str(setting(cfg, "model.equations")),
    }


def model_system(cfg: GenerateConfig, params: PumpParameters) -> SystemMatrices:
    """The matrices of ``params`` in the structure ``[model]`` asks for."""
    return assemble(params, **model_structure(cfg))


def sensor_chain(
    cfg: GenerateConfig, params: PumpParameters, role: str, world: WorldDraw
) -> tuple[np.ndarray, np.ndarray]:
    """The sensing rows (C, 13) and the gain (C,) [1] of each channel of one recording.

    Gain: the drift of the recording times, where the changes apply (``role == "test"``,
    or every role with ``sensors.changes_apply_to = "all"``), ``gain_common``, the
    channel's ``gain`` and its ``sign``. Rows: the channel's own axis, or where the
    changes apply and ``sensors.axis`` names the channel, ``cos a u_own + sin a
    u_toward`` at its point (``worlds.sensor_axes``).
    """
    changed = role == "test" or setting(cfg, "sensors.changes_apply_to") == "all"
    rows = channel_rows(params, cfg.channels)
    gains = np.array(world.drift, dtype=float)
    if not changed:
        return rows, gains
    gains = gains * float(setting(cfg, "sensors.gain_common"))
    fixed, sign = setting(cfg, "sensors.gain"), setting(cfg, "sensors.sign")
    axes = sensor_axes(cfg)
    for i, ch in enumerate(cfg.channels):
        gains[i] *= float(fixed.get(ch, 1.0)) * float(sign.get(ch, 1))
        if ch in axes:
            toward, c, s = axes[ch]
            point = resolve_point(parse_channel(ch)[0]).kinematics(params)
            rows[i] = c * rows[i] + s * point[axis_index(toward)]
    return rows, gains


@functools.lru_cache(maxsize=4)
def _cos_sin(omega: float, fs: float, n_samples: int, orders: tuple[int, ...]) -> np.ndarray:
    """``[cos | sin](k omega t)`` (N, 2H) at ``t = j / fs``; cached per operating point."""
    E = harmonic_basis(np.arange(n_samples) / fs, np.asarray(orders), omega)
    out = np.concatenate([E.real, E.imag], axis=1)
    out.setflags(write=False)
    return out


class ChannelSynth:
    """Evaluates harmonic series at fixed sample times (shared by one operating point)."""

    def __init__(self, omega: float, fs: float, n_samples: int, orders: np.ndarray):
        self.omega = float(omega)
        self.fs = float(fs)
        self.n_samples = int(n_samples)
        self.orders = np.asarray(orders)
        # Re(sum_k A_k exp(i k omega t)) = [cos | sin] @ [Re A; -Im A] is one real product.
        self._CS = _cos_sin(
            self.omega, float(fs), int(n_samples), tuple(int(k) for k in self.orders)
        )

    def amplitudes(
        self, X: np.ndarray, T: np.ndarray, start_angle: float, sensor: np.ndarray | None = None
    ) -> np.ndarray:
        """One-sided complex acceleration amplitudes (H, C) [m/s^2] at channels ``T`` (C, 13).

        ``X`` are the one-sided amplitudes (H, 13) from ``harmonic_amplitudes``;
        ``sensor`` an optional complex response per order (H,).
        """
        return channel_acceleration(X, T, self.orders, self.omega, start_angle, sensor)

    def evaluate(self, A: np.ndarray) -> np.ndarray:
        """``sum_k Re(A_k exp(i k omega t))`` at the sample times, (N, C)."""
        return self._CS @ np.concatenate([A.real, -A.imag], axis=0)

    def evaluate_rows(self, A: np.ndarray) -> np.ndarray:
        """``evaluate(A).T`` (C, N), computed in that layout (one row per signal)."""
        return np.concatenate([A.real, -A.imag], axis=0).T @ self._CS.T

    def evaluate_at_angle(self, A: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``sum_k Re(A_k exp(i k phi))`` (C, N) at the shaft angles ``phi`` (N,) [rad].

        The angle-domain model of a speed ripple: ``phi = theta(t) - theta_0`` at the
        sample times (``A`` holds ``theta_0``, as ``amplitudes`` puts it).
        """
        E = harmonic_basis(phi, self.orders, 1.0)
        return (E @ A).real.T

    def evaluate_frequencies(
        self, A: np.ndarray, frequency_orders: np.ndarray, block: int = 4096
    ) -> np.ndarray:
        """``sum_f Re(A_f exp(i o_f omega t))`` (C, N) at the sample times; ``A`` (F, C).

        ``o_f`` are any multiples of ``omega`` (the sidebands of a speed ripple). Integer
        ``o_f`` (an integer ripple order) are placed on the orders ``0, 1, ..., max``, whose
        basis is a cumulative product (``simulate.solve.harmonic_basis``); the basis is
        built ``block`` samples at a time (memory ``block x F``).
        """
        o = np.asarray(frequency_orders, dtype=float)
        if o.size and np.all(o == np.round(o)) and o.min() >= 0:
            dense = np.zeros((int(o.max()) + 1, A.shape[1]), dtype=complex)
            dense[o.astype(int)] = A
            A, o = dense, np.arange(dense.shape[0])
        t = np.arange(self.n_samples) / self.fs
        out = np.empty((A.shape[1], t.size))
        for s in range(0, t.size, block):
            E = harmonic_basis(t[s : s + block], o, self.omega)
            out[:, s : s + block] = (E @ A).real.T
        return out


def butterworth2(f: np.ndarray, fc: float) -> np.ndarray:
    """Complex response of a 2-pole Butterworth low-pass with corner ``fc`` [Hz] at ``f`` [Hz]."""
    x = np.asarray(f, dtype=float) / fc
    return 1.0 / (1.0 - x**2 + 1j * math.sqrt(2.0) * x)


def recording_params(
    unit_params: PumpParameters, omega: float, p1: float, dp: float, element: str, draw: Draw
) -> PumpParameters:
    """Parameters of one recording: the unit at its operating point with its wear.

    The same as ``element_wear`` applied for the graded element and then for each swept
    one, in one validated copy.
    """
    changes: dict[str, float] = {"omega": omega, "p1": p1, "dp": dp}
    wear_changes(unit_params, element, draw.wear_factor, changes)
    for other, f in draw.sweep:
        wear_changes(unit_params, other, f, changes)
    return unit_params.replace(**changes)


@dataclass(frozen=True)
class Measured:
    acceleration: np.ndarray  # (N, C) float32 [m/s^2]
    clean_rms: np.ndarray  # (C,) [m/s^2]
    noise_rms: np.ndarray  # (C,) [m/s^2]


def measure(
    clean: np.ndarray,
    clean_rms: np.ndarray,
    draw: Draw,
    cfg: GenerateConfig,
    rng: np.random.Generator,
) -> Measured:
    """Add the measurement chain's noise and quantisation to the clean signals.

    ``clean_rms`` [m/s^2] is the exact RMS of each periodic clean signal (from its
    harmonics), which defines the SNR independently of the recording length.
    """
    x = np.array(clean, dtype=np.float32)
    noise_rms = measure_into(x, clean_rms, draw, cfg, rng)
    return Measured(x, clean_rms, noise_rms)


def measure_into(
    x: np.ndarray,
    clean_rms: np.ndarray,
    draw: Draw,
    cfg: GenerateConfig,
    rng: np.random.Generator,
    *,
    buffer: np.ndarray | None = None,
) -> np.ndarray:
    """``measure`` in place: ``x`` (N, C) float32 [m/s^2], any strides; returns the noise RMS.

    The noise is drawn as one (N, C) float32 block from ``rng`` whatever the layout of
    ``x``, so a recording's numbers do not depend on how the shard stores them; into
    ``buffer`` (N, C) float32, C-contiguous, when given (a shard reuses one for all its
    recordings). Each step is the same float32 operation as ``x += noise`` and
    ``round(x / step) * step`` clipped, carried out in ``x``'s own layout.
    """
    xt = x.T  # (C, N): a shard's signals are contiguous per channel
    if math.isinf(draw.snr_db):
        noise_rms = np.zeros_like(clean_rms)
    else:
        noise_rms = clean_rms * 10.0 ** (-draw.snr_db / 20.0)
        if buffer is None:
            noise = rng.standard_normal(x.shape, dtype=np.float32)
        elif buffer.shape != x.shape or buffer.dtype != np.float32:
            raise ValueError(f"buffer must be float32 {x.shape}, got {buffer.dtype} {buffer.shape}")
        else:
            noise = rng.standard_normal(dtype=np.float32, out=buffer)
        noise *= noise_rms.astype(np.float32)[None, :]
        np.add(xt, noise.T, out=xt)
    bits = cfg.noise.adc_bits
    if bits > 0:
        fsc = cfg.noise.adc_full_scale
        step = 2.0 * fsc / 2.0**bits
        q = np.divide(xt, step)
        np.round(q, out=q)
        np.multiply(q, step, out=q)
        np.clip(q, -fsc, fsc - step, out=xt)
    return noise_rms


def clean_amplitudes(
    cfg: GenerateConfig,
    synth: ChannelSynth,
    params: PumpParameters,
    draw: Draw,
    *,
    system: SystemMatrices | None = None,
    rows: np.ndarray | None = None,
    gains: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration amplitudes (H, C) at the channels (sensor applied) and their exact RMS (C,).

    ``system``: the assembled matrices of ``params``, when the caller has them already;
    ``rows`` (C, 13) the channels' sensing rows (default ``channel_rows``) and ``gains``
    (C,) their gains [1] (``sensor_chain``; default none).
    """
    if draw.course not in ALL_COURSES:
        raise ValueError(f"unknown course {draw.course!r}")
    S = system if system is not None else assemble(params)
    X = harmonic_amplitudes(params, synth.orders, course=draw.course, system=S)
    T = channel_rows(params, cfg.channels) if rows is None else rows
    A = synth.amplitudes(X, T, draw.start_angle, _band_limit(cfg, synth.orders, params.omega))
    if gains is not None:
        A = A * gains[None, :]
    return A, harmonic_rms(A, synth.orders)


def _band_limit(cfg: GenerateConfig, orders: np.ndarray, omega: float) -> np.ndarray | None:
    fc = cfg.noise.band_limit_hz
    return butterworth2(orders * omega / (2 * math.pi), fc) if fc > 0 else None


def rippled_amplitudes(
    cfg: GenerateConfig,
    synth: ChannelSynth,
    params: PumpParameters,
    draw: Draw,
    phase: float,
    *,
    system: SystemMatrices,
    rows: np.ndarray | None = None,
    gains: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A rippled recording (``speed_ripple_model = "exact"``): frequencies, amplitudes, RMS.

    ``simulate.ripple.sideband_response`` read at the channels as acceleration (the band
    limit at each frequency, then ``gains``). Returns the frequencies as multiples of
    ``omega`` (F,), the one-sided amplitudes (F, C) [m/s^2] and the RMS (C,) over all
    frequencies (exact over a revolution for an integer ripple order, the long-time
    RMS otherwise).
    """
    freq, X = sideband_response(
        params,
        synth.orders,
        float(setting(cfg, "operating_points.speed_ripple")),
        float(setting(cfg, "operating_points.speed_ripple_order")),
        phase,
        start_angle=draw.start_angle,
        course=draw.course,
        system=system,
    )
    T = channel_rows(params, cfg.channels) if rows is None else rows
    A = channel_acceleration(X, T, freq, params.omega, sensor=_band_limit(cfg, freq, params.omega))
    if gains is not None:
        A = A * gains[None, :]
    return freq, A, harmonic_rms(A, freq)


def ripple_angle(cfg: GenerateConfig, synth: ChannelSynth, phase: float) -> np.ndarray:
    """``theta(t) - theta_0`` [rad] at the sample times (``speed_ripple_model = "angle"``)."""
    t = np.arange(synth.n_samples) / synth.fs
    return shaft_angle(
        t,
        synth.omega,
        float(setting(cfg, "operating_points.speed_ripple")),
        float(setting(cfg, "operating_points.speed_ripple_order")),
        phase,
    )
