"""`EventSimulator`: frames of linear luminance → DVS events (CONTRACTS.md "Events").

The pixel model, term by term (units in brackets; all switchable through `DVSConfig`):

* **Input** — linear luminance I, 1.0 = full scale: float32 frames as they are, uint8 frames as value/255.
  Renderers produce sRGB; converting sRGB to linear luminance is the renderer's job (e.g. Rec. 709 luma of the
  linearised RGB), not the simulator's. Values above 1 are allowed (HDR); negative, NaN or inf are errors.
* **Log response** [log units] — L = log(I + log_eps); with ``linlog_threshold`` = I_th > 0, below I_th the
  response is the tangent line of that curve at I_th (linear in I, v2e-style lin-log for 8-bit inputs).
* **Photoreceptor low-pass** [Hz] — with ``cutoff_hz`` > 0 the log signal passes a first-order low-pass whose
  cutoff scales with the new sample's luminance (v2e): f_c = cutoff_hz·(min(I, 1) + a)/(1 + a), a =
  ``cutoff_intensity_offset``. Per sample the filtered value moves towards the input by α = 1 − exp(−2π f_c Δt),
  the exact step response of the filter for an input held over Δt, so a step reaches 1 − 1/e ≈ 63 % after one
  time constant 1/(2π f_c) whatever the frame rate. The filter starts at the first frame's value. (For float
  frames α is evaluated as a degree-9 polynomial in I interpolated at Chebyshev nodes per frame interval when it
  is within 1e-6 of the exact α, else with a float32 exp, error ~1e-7; both are O(1) per pixel and per frame, and
  a frame interval that changes every frame costs only ~0.05 ms for the polynomial.) The cost per frame does not
  depend on the frame interval: there is no sub-stepping; the filter is the per-sample step above and the filtered
  signal is interpolated linearly between samples (next item).
* **Interpolation** (ESIM) — between two consecutive samples at t_prev and t the (filtered) log intensity is
  interpolated linearly, and **every** threshold crossing gets its own timestamp: the crossing time of the level
  ref ± k·C on that line. A ramp of ΔL over Δt from the reference yields ⌊ΔL/C⌋ events at
  t_prev + k·C/ΔL·Δt (k = 1, 2, …). Event times are the first integer µs at or after the crossing (ceil), so
  they lie in (t_prev, t].
* **Thresholds and reference** [log units] — each pixel has its own C_on, C_off ~ N(pos/neg_threshold,
  threshold_sigma²), clamped to ≥ ``min_threshold``, drawn once at construction (fixed-pattern noise; kept by
  `reset`). The pixel remembers a reference level ref (set to L at the first frame). An ON event fires when
  L − ref reaches +C_on and moves ref up by exactly C_on; an OFF event when it reaches −C_off, moving ref down by
  C_off (ESIM/v2e: one threshold per event, so no change is ever lost or double-counted).
* **Refractory period** [µs] — no event fires within ``refractory_us`` after the pixel's previous event (real
  crossing times, not rounded ones). During the period the reference does not move; if at its end the signal is
  still a threshold or more from the reference, the event fires exactly at the end of the period (then the next
  one can follow one period later, and so on): refractory delays and rate-limits events but, as in v2e, keeps
  the brightness change they encode.
* **Leak events** [Hz] — junction leakage makes the reference sink at leak_rate_i·C_on,i per second, so a static
  pixel emits ON events at leak_rate_i; leak_rate_i = leak_rate_hz·exp(σ z_i − σ²/2), z_i ~ N(0,1),
  σ = ``leak_rate_sigma`` (log-normal, mean-preserving). The drift is part of L − ref, so leak events get exact
  crossing times and interact with signal events; at the first frame each pixel's leak phase is drawn uniformly
  (ref = L − u·C_on, u ~ U[0, 1)) so leak events do not start in sync.
* **Shot noise** [Hz] — spurious events, a Poisson process per pixel with rate shot_noise_rate_hz·(1 − (1 − b)·
  min(I, 1)), b = ``shot_noise_bright_factor`` (darker pixels are noisier), ON or OFF with probability ½, at a
  uniform integer µs in (t_prev, t]. They are additive: they do not move the reference or start a refractory
  period (so the configured rate is exactly the rate observed). Sampled per frame as a Poisson count at the
  dark-pixel rate over all pixels, thinned by the intensity factor (exact for a Poisson process).

Randomness: one `numpy.random.Generator(seed)` draws the fixed pattern at construction, then the leak phases and
shot noise as frames arrive. `reset` rewinds the generator to its state right after the fixed pattern, so a
reset simulator replays exactly the events of a fresh one: same frames + same seed → identical events.

Output: `EVENT_DTYPE` events sorted by t, equal t ordered by pixel index y·W + x (then generation order).
"""

from __future__ import annotations

import copy
import functools
import numbers

import numpy as np

from chronofuse.io import EVENT_DTYPE
from simbench.events import _kernels as K
from simbench.events.config import DVSConfig

_INITIAL_CAPACITY = 1 << 14
_ALPHA_POLY_DEG = 9
_ALPHA_CHECK_POINTS = 1025


@functools.lru_cache(maxsize=1)
def _alpha_fit_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(nodes, inverse Vandermonde, check grid) for interpolating α(x), x ∈ [0, 1], by a degree-9 polynomial
    (highest degree first) at the Chebyshev nodes of the first kind; the grid is where its error is checked."""
    j = np.arange(_ALPHA_POLY_DEG + 1)
    nodes = 0.5 + 0.5 * np.cos(np.pi * (j + 0.5) / (_ALPHA_POLY_DEG + 1))
    inv_vander = np.linalg.inv(np.vander(nodes, _ALPHA_POLY_DEG + 1))
    return nodes, inv_vander, np.linspace(0.0, 1.0, _ALPHA_CHECK_POINTS)


class EventSimulator:
    """DVS pixel array fed with luminance frames at increasing times (see the module docstring for the model).

    Args:
        height, width: sensor size in px (each 1 … 65535).
        config: pixel parameters (default `DVSConfig.clean()`).
        seed: seed of the `numpy.random.Generator` behind all randomness.
    """

    def __init__(self, height: int, width: int, config: DVSConfig | None = None, seed: int = 0) -> None:
        for name, v in (("height", height), ("width", width)):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 1 <= int(v) <= 65535:
                raise ValueError(f"{name} must be an integer in [1, 65535], got {v!r}")
        if config is None:
            config = DVSConfig.clean()
        if not isinstance(config, DVSConfig):
            raise ValueError(f"config must be a DVSConfig, got {type(config).__name__}")
        self.height, self.width = int(height), int(width)
        self.config = config
        self.seed = seed
        n = self.height * self.width
        cfg = config
        rng = np.random.default_rng(seed)
        # fixed pattern: always drawn in this order, so changing one parameter leaves the other patterns alone
        z_on, z_off, z_leak = rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)
        self._con = np.maximum(cfg.pos_threshold + cfg.threshold_sigma * z_on, cfg.min_threshold).astype(np.float32)
        self._coff = np.maximum(cfg.neg_threshold + cfg.threshold_sigma * z_off, cfg.min_threshold).astype(np.float32)
        self._e_on = np.exp(self._con.astype(np.float64))       # band of the reference (clean pixel)
        self._e_off = np.exp(-self._coff.astype(np.float64))
        s = cfg.leak_rate_sigma
        self._leak_hz = cfg.leak_rate_hz * np.exp(s * z_leak - 0.5 * s * s)
        #: reference drift of each pixel, log units per µs (leak rate × its ON threshold)
        self._slope = (self._leak_hz * self._con * 1e-6).astype(np.float32)
        self._rng = rng
        self._rng_state = copy.deepcopy(rng.bit_generator.state)
        self._general = cfg.cutoff_hz > 0 or cfg.leak_rate_hz > 0
        # uint8 look-up tables: linear luminance and log response of each code
        codes = np.arange(256, dtype=np.float64) / 255.0
        self._lin_lut = codes.astype(np.float32)
        self._log_lut = np.array([K.response(c, cfg.log_eps, cfg.linlog_threshold) for c in codes],
                                 dtype=np.float32)
        self._alpha_dt = -1
        self._alpha_u8 = np.zeros(256, np.float32)
        self._alpha_poly = np.zeros(1, np.float32)
        self._alpha_k = 0.0
        self._lp_mode = 0
        cap = _INITIAL_CAPACITY
        self._o_t = np.empty(cap, np.int64)
        self._o_i = np.empty(cap, np.int64)
        self._o_p = np.empty(cap, np.uint8)
        self._log_buf = np.empty(n, np.float32)
        self._flag = np.zeros(n, np.bool_)
        self._act = np.empty(n, np.int64)
        # the clean pixel with one threshold pair everywhere and no refractory period has a leaner pass 2
        self._uniform = (not self._general and cfg.threshold_sigma == 0 and cfg.refractory_us == 0)
        self.reset()

    # -- public API ---------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget all per-pixel state (reference, filter, refractory, time); keep the fixed pattern and rewind
        the random generator, so the next frames produce the same events as on a fresh simulator."""
        self._rng.bit_generator.state = copy.deepcopy(self._rng_state)
        self._t_prev: int | None = None
        n = self.height * self.width
        self._ref = np.zeros(n, np.float64)          # clean: reference level; general: leak-compensated R
        self._last_ev = np.full(n, -np.inf)
        self._sig_old = np.zeros(n, np.float32)      # clean: luminance; general: filtered log intensity
        self._sig_new = np.zeros(n, np.float32)
        if not self._general:
            self._lo = np.zeros(n, np.float32)
            self._hi = np.zeros(n, np.float32)

    @property
    def pos_thresholds(self) -> np.ndarray:
        """Per-pixel ON thresholds C_on (H, W), log units (a float64 copy)."""
        return self._con.reshape(self.height, self.width).astype(np.float64)

    @property
    def neg_thresholds(self) -> np.ndarray:
        """Per-pixel OFF thresholds C_off (H, W), log units (a float64 copy)."""
        return self._coff.reshape(self.height, self.width).astype(np.float64)

    @property
    def leak_rates_hz(self) -> np.ndarray:
        """Per-pixel leak-event rates (H, W), Hz (a float64 copy)."""
        return self._leak_hz.reshape(self.height, self.width).copy()

    def feed(self, frame: np.ndarray, t_us: int) -> np.ndarray:
        """Feed the frame sampled at `t_us`; return the events in (t_prev, t_us] as `EVENT_DTYPE`, sorted by t.

        Args:
            frame: (H, W) float32 linear luminance (nominally [0, 1]) or uint8 (value/255).
            t_us: sample time in integer µs, ≥ 0 and strictly greater than the previous one.

        The first call after construction or `reset` sets the reference and returns no events.
        Raises ValueError naming the problem for a wrong shape or dtype, NaN/inf, negative luminance, or a
        non-increasing or non-integer time; the simulator's state is then unchanged.
        """
        flat, is_u8 = self._check_frame(frame)
        t1 = self._check_time(t_us)
        if self._t_prev is None:
            if not is_u8:
                self._raise_bad_values(flat)
            self._first(flat, is_u8, t1)
            self._t_prev = t1
            return np.empty(0, EVENT_DTYPE)
        t0 = self._t_prev
        dt = t1 - t0
        act = self._pass1(flat, is_u8, t0, t1)
        n = self._pass2(act, t0, dt)
        self._sig_old, self._sig_new = self._sig_new, self._sig_old
        shot = self._shot_noise(flat, is_u8, t0, dt)
        self._t_prev = t1
        return self._sorted_output(n, shot, t0, dt)

    # -- validation ---------------------------------------------------------------------------------------
    def _check_frame(self, frame: np.ndarray) -> tuple[np.ndarray, bool]:
        if not isinstance(frame, np.ndarray):
            raise ValueError(f"frame must be a numpy array, got {type(frame).__name__}")
        if frame.shape != (self.height, self.width):
            raise ValueError(f"frame shape {frame.shape} does not match the sensor (H, W) = "
                             f"({self.height}, {self.width})")
        if frame.dtype == np.uint8:
            return np.ascontiguousarray(frame).reshape(-1), True
        if frame.dtype != np.float32:
            raise ValueError(f"frame dtype must be float32 (linear luminance) or uint8, got {frame.dtype}")
        return np.ascontiguousarray(frame).reshape(-1), False

    def _raise_bad_values(self, flat: np.ndarray) -> None:
        code, idx = K.check_frame_f32(flat)
        if code:
            y, x = divmod(int(idx), self.width)
            what = {1: "NaN", 2: "inf", 3: f"negative luminance {float(flat[idx])}"}[int(code)]
            raise ValueError(f"frame contains {what} at (y={y}, x={x})")

    def _check_time(self, t_us: int) -> int:
        if type(t_us) is int and t_us >= 0 and (self._t_prev is None or t_us > self._t_prev):
            return t_us                                   # the common case, without the generic checks
        if isinstance(t_us, bool) or not isinstance(t_us, numbers.Integral):
            if isinstance(t_us, (float, np.floating)) and float(t_us).is_integer():
                t_us = int(t_us)
            else:
                raise ValueError(f"t_us must be an integer number of µs, got {t_us!r}")
        t = int(t_us)
        if t < 0:
            raise ValueError(f"t_us must be >= 0, got {t}")
        if self._t_prev is not None and t <= self._t_prev:
            raise ValueError(f"t_us not strictly increasing: {t} <= previous {self._t_prev} µs")
        return t

    # -- internals ----------------------------------------------------------------------------------------
    def _log_response(self, flat: np.ndarray) -> np.ndarray:
        """log(I + eps) (with lin-log below the threshold) of a float32 frame, float32, into a reused buffer."""
        cfg = self.config
        out = self._log_buf
        with np.errstate(invalid="ignore", divide="ignore"):   # bad values are reported by pass 1
            np.add(flat, np.float32(cfg.log_eps), out=out)
            np.log(out, out=out)
        th = cfg.linlog_threshold
        if th > 0:
            m = flat < th
            if m.any():
                out[m] = np.log(th + cfg.log_eps) + (flat[m] - th) / (th + cfg.log_eps)
        return out

    def _first(self, flat: np.ndarray, is_u8: bool, t_us: int) -> None:
        cfg = self.config
        L = (self._log_lut[flat] if is_u8 else self._log_response(flat)).astype(np.float64)
        if self._general:
            self._sig_old[:] = L                          # the filter starts in steady state
            R = L.copy()
            if cfg.leak_rate_hz > 0:                      # random leak phase: ref = L − u·C_on
                R -= self._rng.random(L.size) * self._con
            self._ref[:] = R + self._slope.astype(np.float64) * t_us
        else:
            self._sig_old[:] = self._lin_lut[flat] if is_u8 else flat
            self._ref[:] = L
            K.init_bounds(self._ref, self._con, self._coff, self._e_on, self._e_off, cfg.log_eps,
                          cfg.linlog_threshold, self._lo, self._hi)

    def _alpha_tables(self, dt: int) -> None:
        """Low-pass α tables for interval `dt` µs (recomputed only when the frame interval changes)."""
        if dt == self._alpha_dt:
            return
        cfg = self.config
        a = cfg.cutoff_intensity_offset
        k = 2 * np.pi * cfg.cutoff_hz * dt * 1e-6 / (1 + a)
        self._alpha_k = float(k)
        self._alpha_u8 = (1.0 - np.exp(-k * (np.arange(256) / 255.0 + a))).astype(np.float32)
        # float frames: a polynomial in min(I, 1) (vectorises), unless it cannot reach 1e-6 (then exact exp).
        # Interpolation at fixed Chebyshev nodes is one small mat-vec (no least-squares fit), so a frame interval
        # that changes every frame (adaptive frame steps) costs ~0.1 ms here, not a fit per frame.
        nodes, inv_vander, grid = _alpha_fit_tables()
        poly = (inv_vander @ (1.0 - np.exp(-k * (nodes + a)))).astype(np.float32)
        err = np.abs(np.polyval(poly.astype(np.float64), grid) - (1.0 - np.exp(-k * (grid + a)))).max()
        self._alpha_poly = poly
        self._lp_mode = 1 if err < 1e-6 else 2
        self._alpha_dt = dt

    def _pass1(self, flat: np.ndarray, is_u8: bool, t0: int, t1: int) -> np.ndarray:
        """Vectorised pass over all pixels: new signal into the scratch buffer, flags; returns flagged pixels."""
        cfg = self.config
        if self._general:
            use_lp = cfg.cutoff_hz > 0
            if use_lp:
                self._alpha_tables(t1 - t0)
            if is_u8:
                bad = K.general_pass1_u8(flat, self._log_lut, self._sig_old, self._sig_new, self._ref, self._slope,
                                         self._con, self._coff, use_lp, self._alpha_u8, t0, t1, self._flag)
            else:
                bad = K.general_pass1_f32(flat, self._log_response(flat), self._sig_old, self._sig_new, self._ref,
                                          self._slope, self._con, self._coff, self._lp_mode if use_lp else 0,
                                          self._alpha_poly, self._alpha_k, cfg.cutoff_intensity_offset, t0, t1,
                                          self._flag)
        else:
            check_prev = cfg.refractory_us > 0        # only refractory can leave a pixel outside its band
            if is_u8:
                bad = K.clean_pass1_u8(flat, self._lin_lut, self._sig_old, self._sig_new, self._lo, self._hi,
                                       check_prev, self._flag)
            else:
                bad = K.clean_pass1_f32(flat, self._sig_old, self._sig_new, self._lo, self._hi, check_prev,
                                        self._flag)
        if bad:
            self._raise_bad_values(flat)
        return self._act[:K.compact_flags(self._flag, self._act)]

    def _pass2(self, act: np.ndarray, t0: int, dt: int) -> int:
        """Events of the flagged pixels into the buffers (grown as needed); returns their number."""
        cfg = self.config
        refr = float(cfg.refractory_us)
        n, k = 0, 0
        while True:
            if self._uniform:
                n, k = K.clean_pass2_uniform(act, act.size, self._sig_old, self._sig_new, self._ref, self._lo,
                                             self._hi, float(self._con[0]), float(self._coff[0]),
                                             float(self._e_on[0]), float(self._e_off[0]), cfg.log_eps,
                                             cfg.linlog_threshold, t0, dt, self._o_t, self._o_i, self._o_p, n, k)
            elif self._general:
                n, k = K.general_pass2(act, self._sig_old, self._sig_new, self._ref, self._slope, self._last_ev,
                                       self._con, self._coff, t0, dt, refr, self._o_t, self._o_i, self._o_p, n, k)
            else:
                n, k = K.clean_pass2(act, self._sig_old, self._sig_new, self._ref, self._lo, self._hi,
                                     self._last_ev, self._con, self._coff, self._e_on, self._e_off, cfg.log_eps,
                                     cfg.linlog_threshold, t0,
                                     dt, refr, self._o_t, self._o_i, self._o_p, n, k)
            if k >= act.size:
                return n
            self._grow(n)

    def _grow(self, n: int) -> None:
        cap = 2 * self._o_t.size
        for name in ("_o_t", "_o_i", "_o_p"):
            old = getattr(self, name)
            new = np.empty(cap, old.dtype)
            new[:n] = old[:n]
            setattr(self, name, new)

    def _shot_noise(self, flat: np.ndarray, is_u8: bool, t0: int, dt: int):
        """Shot-noise events of this interval as (t, pixel, p) arrays ordered by pixel, or None."""
        cfg = self.config
        if cfg.shot_noise_rate_hz <= 0:
            return None
        rng = self._rng
        N = flat.size
        k = int(rng.poisson(cfg.shot_noise_rate_hz * dt * 1e-6 * N))
        if k == 0:
            return None
        u = rng.random((4, k))
        idx = np.minimum((u[0] * N).astype(np.int64), N - 1)
        lum = self._lin_lut[flat[idx]] if is_u8 else flat[idx]
        keep = u[1] < 1.0 - (1.0 - cfg.shot_noise_bright_factor) * np.minimum(lum, 1.0)
        idx = idx[keep]
        t = t0 + 1 + np.minimum((u[2][keep] * dt).astype(np.int64), dt - 1)
        p = (u[3][keep] < 0.5).astype(np.uint8)
        order = np.argsort(idx, kind="stable")
        return t[order], idx[order], p[order]

    def _sorted_output(self, n: int, shot, t0: int, dt: int) -> np.ndarray:
        s_t, s_i, s_p = self._o_t, self._o_i, self._o_p
        if shot is not None and shot[0].size:
            s_t, s_i, s_p = K.merge_by_pixel(s_t, s_i, s_p, n, shot[0], shot[1], shot[2])
            n = s_t.size
        out = np.empty(n, EVENT_DTYPE)
        if n == 0:
            return out
        cols = (out["t"], out["x"], out["y"], out["p"])
        if dt <= max(4 * n, 1 << 16):
            K.counting_sort_into(s_t, s_i, s_p, n, t0, dt, self.width, *cols)
        else:
            order = np.argsort(s_t[:n], kind="stable")
            K.scatter_into(order, s_t, s_i, s_p, self.width, *cols)
        return out
