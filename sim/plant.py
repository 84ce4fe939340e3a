"""The simulated rig plant (SI), stepped one control cycle at a time with the drive held (ZOH).

`Plant(config, scenario, seed).step(drive_v) -> (measured force N, measured displacement m)`.
Per cycle: the DAC quantizes and saturates the drive; the structure, the exciter (amplifier lag,
actuator mass with its own friction, stinger) and the Coulomb joints advance exactly; the load cell
(noise, ADC resolution, range) and the encoder (counts) are read at the end of the cycle.

Stick-slip is exact up to errors of order (cycle / 2^10)^2: each stick configuration of the
contacts is linear, its exact ZOH step is cached (`sim.plant_dynamics`), and a cycle is checked at
its end for an event (a sliding contact's velocity through zero, a stuck contact's holding force
beyond its static level) or a hint of one inside it (a velocity minimum near zero, a holding force
near its limit). Only then is the cycle redone in dyadic pieces that halve around the event down
to cycle / 2^10, the event located inside the last piece by interpolation; the contact changes
state there (sticks, or slides on, either way) and the cycle is finished in the new configuration.
This assumes that no contact velocity has two extrema inside one piece: pieces are kept shorter
than a quarter of the plant's shortest natural period.

The ambient force and the load cell's noise, and the run-to-run scatter of the joints' friction
levels, come from `seed`: the same seed gives the same run, `reset()` restarts it. In direct mode
(a test mode, no exciter) the measured force is the force held over the cycle just ended, so its
fundamental lags the samples by half a cycle.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from math import floor as _floor

import numpy as np
from numpy.typing import NDArray

from sim.plant_config import SAFE, PlantConfig, load_plant
from sim.plant_dynamics import (
    FRICTION0,
    LEVELS,
    Assembly,
    Configuration,
    Contact,
    Discretization,
    assemble,
)

__all__ = ["EnergyTerms", "Plant", "PlantConfig", "PlantError", "load_plant"]

_NOISE_BLOCK = 4096


def _gaussian(seed: np.random.SeedSequence, std: float) -> Iterator[float]:
    """Seeded N(0, std^2) samples, drawn in blocks (one numpy draw per cycle would cost more
    than the cycle's step); `next()` on it is cheap (a C iterator over the block's list, no
    generator resumed per sample)."""
    rng = np.random.default_rng(seed)
    return itertools.chain.from_iterable(
        (std * rng.standard_normal(_NOISE_BLOCK)).tolist() for _ in itertools.repeat(None))


def _hermite_root(ga: float, da: float, gb: float, db: float) -> float:
    """The root in [0, 1] of the cubic Hermite interpolant of values ga > 0 >= gb and slopes da,
    db (per unit interval): Newton from the secant estimate, the secant where Newton leaves."""
    drop = ga - gb
    secant = ga / drop
    x = secant
    for _ in range(4):  # float literals: float x float is CPython's fast path, int x float is not
        x2 = x * x
        x3 = x2 * x
        p = ((2.0 * x3 - 3.0 * x2 + 1.0) * ga + (x3 - 2.0 * x2 + x) * da
             + (3.0 * x2 - 2.0 * x3) * gb + (x3 - x2) * db)
        dp = ((6.0 * x2 - 6.0 * x) * drop + (3.0 * x2 - 4.0 * x + 1.0) * da
              + (3.0 * x2 - 2.0 * x) * db)
        if dp == 0.0:
            return secant
        x -= p / dp
        if not 0.0 <= x <= 1.0:
            return secant
    return x


class PlantError(ValueError):
    """A drive value or plant parameter the plant cannot run with; the message names it."""


@dataclass(frozen=True)
class EnergyTerms:
    """Energy since the last reset, J: the work of the exciter's force (`input_j`), the viscous and
    friction losses, the kinetic energy removed where a stopping contact's velocity is set to zero
    (`event_j`, of the order of the event resolution), and the stored (kinetic + elastic) energy."""

    input_j: float
    viscous_j: float
    friction_j: float
    event_j: float
    stored_j: float

    @property
    def residual_j(self) -> float:
        """input - losses - stored: zero up to round-off for an exact integration."""
        return self.input_j - self.viscous_j - self.friction_j - self.event_j - self.stored_j


class Plant:
    """The rig plant of `config` in `scenario`, with noise and friction scatter from `seed`.

    `track_energy=True` also accumulates the energy terms (slower; for tests).
    """

    def __init__(self, config: PlantConfig, scenario: str = SAFE, seed: int = 0, *,
                 track_energy: bool = False) -> None:
        self.config = config
        self.scenario = scenario
        self.seed = int(seed)
        self.cycle_s: float = config.cycle_s
        structure = config.structure_for(scenario)
        joints = config.joints()
        dofs = sorted({j.mass for j in joints})
        contacts = tuple(Contact(d, sum(j.static_n for j in joints if j.mass == d),
                                 sum(j.kinetic_n for j in joints if j.mass == d),
                                 tuple(j.name for j in joints if j.mass == d)) for d in dofs)
        self._joint_contact = [dofs.index(j.mass) for j in joints]
        self._joints = joints
        self._asm = asm = assemble(structure, config.driven, contacts, config.exciter)
        self._disc = Discretization(asm, self.cycle_s)
        self._track = track_energy
        f_max = self._disc.highest_frequency_hz()
        # pieces no longer than a quarter of the shortest period (see the module docstring)
        self._l0 = max(0, math.ceil(math.log2(max(4.0 * f_max * self.cycle_s, 1.0))))
        if self._l0 > 8:
            raise PlantError(f"plant: expected natural frequencies below {2 ** 6 / self.cycle_s:g}"
                             f" Hz for a {self.cycle_s:g} s cycle, got {f_max:g} Hz "
                             "(a stinger or element too stiff)")
        self._nc = len(asm.contacts)
        self._piece_s = [self.cycle_s / (1 << level) for level in range(LEVELS + 1)]
        # Python floats, not numpy scalars (slow in scalar arithmetic): the event checks use them
        self._inv_m = [1.0 / float(asm.mass[c.dof]) for c in asm.contacts]
        self._vel_index = [asm.vel(c.dof) for c in asm.contacts]
        self._pos_index = [asm.pos(c.dof) for c in asm.contacts]
        self._hold = asm.holding_rows()
        self._set_sensors()
        self.reset()

    # -- set-up -----------------------------------------------------------------------------
    def _set_sensors(self) -> None:
        s = self.config.sensors
        self._dac_range = s.dac.range_v
        self._dac_lsb = 0.0 if s.dac.bits is None else s.dac.range_v / 2 ** (s.dac.bits - 1)
        self._dac_per_v = 1.0 / self._dac_lsb if self._dac_lsb else 0.0
        self._dac_max_code = 0 if s.dac.bits is None else 2 ** (s.dac.bits - 1) - 1
        self._force_res = s.load_cell.resolution_n
        self._force_noisy = s.load_cell.noise_n > 0
        self._ambient_noise = self.config.ambient.force_noise_n > 0
        self._force_range = s.load_cell.range_n
        self._enc_res = s.encoder.resolution_m
        self._per_force_res = 1.0 / self._force_res if self._force_res else 0.0
        self._per_enc_res = 1.0 / self._enc_res if self._enc_res else 0.0
        self._i_force = 3 * self._nc  # observation index of the true force (then displacement)

    def reset(self) -> None:
        """Back to rest (every contact stuck, no force), time 0, the seed's sequences restarted."""
        scatter_seq, force_seq, ambient_seq = np.random.SeedSequence(self.seed).spawn(3)
        scatter = self.config.structure.friction_scatter
        factors = np.maximum(0.0, 1.0 + scatter * np.random.default_rng(scatter_seq)
                             .standard_normal(len(self._joints)))
        self._fs = [0.0] * self._nc
        self._fk = [0.0] * self._nc
        for j, c, f in zip(self._joints, self._joint_contact, factors, strict=True):
            self._fs[c] += j.static_n * float(f)
            self._fk[c] += j.kinetic_n * float(f)
        for i in range(len(set(self._joint_contact)), self._nc):  # the actuator: no scatter
            self._fs[i] = self._asm.contacts[i].static_n
            self._fk[i] = self._asm.contacts[i].kinetic_n
        self._force_noise = _gaussian(force_seq, self.config.sensors.load_cell.noise_n)
        self._ambient = _gaussian(ambient_seq, self.config.ambient.force_noise_n)
        self._ambient_n = 0.0
        self._a = self._buffer()  # the current state
        self._b = self._buffer()  # a candidate end of a piece
        self._sign = [0] * self._nc  # 0: stuck, +1/-1: sliding that way
        self._config_changed()
        self._obs = [0.0] * (3 * self._nc + 2)
        self._u0 = 0.0
        self._cycles = 0
        self._event_cycles = 0
        self._true_force = 0.0
        self._energy = [0.0, 0.0, 0.0, 0.0]  # input, viscous, friction, event

    def _buffer(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                               NDArray[np.float64], memoryview]:
        """A state buffer [z; obs] and its views: (whole, z, the part a step writes, obs), and the
        whole as a memoryview for the per-cycle input writes (a third of numpy's cost each)."""
        nz, nu = self._asm.n_z, self._asm.n_inputs
        whole = np.zeros(nz + 3 * self._nc + 2)
        return whole, whole[:nz], whole[nu:], whole[nz:], memoryview(whole)

    def _config_changed(self) -> None:
        """Fetch the cached matrices of the current stick configuration."""
        self._cfg = self._disc.configuration(tuple(s == 0 for s in self._sign))
        self._p0 = self._cfg.step(self._l0)

    def prepare(self) -> None:
        """Build the cached matrices of every stick configuration and piece length now, so that
        no cycle pays for a cache miss (several ms each): for a plant stepped in real time (the
        emulated EtherCAT segment). Changes no state: the run is the same with or without it."""
        for stuck in itertools.product((True, False), repeat=self._nc):
            configuration = self._disc.configuration(stuck)
            for level in range(self._l0, LEVELS + 1):
                configuration.step(level)

    # -- stepping ---------------------------------------------------------------------------
    def step(self, drive_v: float) -> tuple[float, float]:
        """Advance one cycle with `drive_v` (V) held; return the measured force (N) and the
        measured displacement of the driven mass (m) at the end of the cycle."""
        u0 = float(drive_v)
        if not -self._dac_range <= u0 <= self._dac_range:  # also NaN
            u0 = self._saturate(u0)
        if self._dac_lsb:
            code = _floor(u0 * self._dac_per_v + 0.5)
            if code > self._dac_max_code:
                code = self._dac_max_code
            u0 = code * self._dac_lsb
        a, b = self._a, self._b
        a[4][0] = b[4][0] = u0
        ambient = 0.0
        if self._ambient_noise:
            ambient = a[4][1] = b[4][1] = next(self._ambient)
        if u0 != self._u0 or ambient != self._ambient_n:
            du, dn = u0 - self._u0, ambient - self._ambient_n
            obs = self._obs
            for r, c_drive, c_ambient in self._cfg.input_deps:
                obs[r] += c_drive * du + c_ambient * dn
            self._u0 = u0
            self._ambient_n = ambient
        if self._l0 == 0:
            np.dot(self._p0, a[1], out=b[2])
            obs = b[3].tolist()
            code = self._check(self._obs, obs, self.cycle_s)
            if not code:
                if self._track:
                    self._account(self._cfg, 0)
                self._a, self._b = b, a
                self._obs = obs
            else:
                self._advance_with_events(obs, code)
                self._event_cycles += 1
        else:
            self._advance_with_events(None, 0)
            self._event_cycles += 1
        self._cycles += 1
        obs = self._obs
        force = self._true_force = obs[self._i_force]
        if self._force_noisy:
            force += next(self._force_noise)
        if self._force_res:
            force = _floor(force * self._per_force_res + 0.5) * self._force_res
        r = self._force_range
        if not -r <= force <= r:
            force = r if force > r else -r
        x = obs[self._i_force + 1]
        if self._enc_res:
            x = _floor(x * self._per_enc_res + 0.5) * self._enc_res
        return force, x

    def _check(self, oa: list[float], ob: list[float], h: float) -> int:
        """0: no event at the end of a piece of length h (s) and no sign of one inside it;
        1: a sign of one inside (a velocity minimum near zero, a holding force near its limit);
        2: an event at its end. oa, ob: the observations at its start and end."""
        nc = self._nc
        signs, static, kinetic = self._sign, self._fs, self._fk
        hint = 0
        for i in range(nc):
            s = signs[i]
            f = ob[i]
            if s == 0:
                fs = static[i]
                if f > fs or f < -fs:
                    return 2
                if (abs(f) + abs(ob[nc + i]) * h > fs
                        and abs(oa[i]) + abs(oa[nc + i]) * h > fs):
                    hint = 1
            else:
                v = s * ob[2 * nc + i]
                if v <= 0.0:
                    return 2
                fk = kinetic[i]
                push_a = s * oa[i] - fk
                push_b = s * f - fk
                if push_a < 0.0 < push_b:  # decelerating, then accelerating: a minimum inside
                    w = h * self._inv_m[i]
                    if s * oa[2 * nc + i] + push_a * w <= 0.0 and v - push_b * w <= 0.0:
                        hint = 1
        return hint

    def _advance_with_events(self, ob: list[float] | None, code: int) -> None:
        """The cycle in dyadic pieces down to cycle / 2^LEVELS around events; the current state is
        in self._a, a candidate piece's end goes to self._b (`ob`, `code`: the observations and
        check of a first piece already tried at the coarsest level). A piece that ends past an
        event is halved, or, the first time, the event's tick is estimated and reached in as few
        pieces as its binary digits (`jump`), one tick being checked there."""
        end = 1 << LEVELS
        l0 = self._l0
        durations = self._piece_s
        check = self._check
        t, jump = 0, 0
        level = l0
        while t < end:
            a, b, cfg = self._a, self._b, self._cfg
            if ob is None:
                np.dot(cfg.step(level), a[1], out=b[2])
                ob = b[3].tolist()
                code = check(self._obs, ob, durations[level])
            if code and level < LEVELS:
                if code == 2 and not jump:
                    jump = self._ticks_before_event(self._obs, ob, level)
                    if jump:
                        level = LEVELS + 1 - jump.bit_length()
                        ob = None
                        continue
                jump = 0
                level += 1
                ob = None
                continue
            if self._track:
                self._account(cfg, level)
            if code == 2:
                self._event_inside(self._obs, ob)
            else:
                self._a, self._b = b, a
                self._obs = ob
            ob = None
            size = 1 << (LEVELS - level)
            t += size
            if jump:
                jump -= size
                level = LEVELS + 1 - jump.bit_length() if jump else LEVELS
                continue
            while level > l0 and t % (1 << (LEVELS - level + 1)) == 0:
                level -= 1

    def _ticks_before_event(self, oa: list[float], ob: list[float], level: int) -> int:
        """Whole ticks (cycle / 2^LEVELS) from the start of a piece at `level` to the first event
        inside it, estimated by the root of the cubic Hermite interpolant of each event function
        (s v, or static level - |holding force|) from its values and rates at the two ends."""
        nc = self._nc
        h = self.cycle_s / (1 << level)
        theta = 1.0
        for i in range(nc):
            s = self._sign[i]
            if s:
                ga, gb = s * oa[2 * nc + i], s * ob[2 * nc + i]
                da = (s * oa[i] - self._fk[i]) * self._inv_m[i] * h
                db = (s * ob[i] - self._fk[i]) * self._inv_m[i] * h
            else:
                fs = self._fs[i]
                ga, gb = fs - abs(oa[i]), fs - abs(ob[i])
                da = -math.copysign(oa[nc + i], oa[i]) * h
                db = -math.copysign(ob[nc + i], ob[i]) * h
            if gb <= 0.0 < ga:
                theta = min(theta, _hermite_root(ga, da, gb, db))
        return int(theta * (1 << (LEVELS - level)))

    def _event_inside(self, oa: list[float], ob: list[float]) -> None:
        """An event inside the finest piece from self._a to self._b (observations oa, ob): the
        state where the first event function (s v of a sliding contact, static level - |holding
        force| of a stuck one) crosses zero, by linear interpolation, the transition there, and
        the rest of the piece in the new configuration by one Euler step (both errors are of the
        order of the piece squared, 6e-14 s^2 at a 1 ms cycle)."""
        nc = self._nc
        crossing = {}
        for i in range(nc):
            s = self._sign[i]
            if s:
                ga, gb = s * oa[2 * nc + i], s * ob[2 * nc + i]
            else:
                ga, gb = self._fs[i] - abs(oa[i]), self._fs[i] - abs(ob[i])
            if gb <= 0.0:
                crossing[i] = ga / (ga - gb) if ga > 0.0 else 0.0
        theta = min(crossing.values(), default=0.0)
        za, zb = self._a[1], self._b[1]
        za += theta * (zb - za)
        self._transition({i for i, th in crossing.items() if th <= theta})
        za += ((1.0 - theta) * self.cycle_s / (1 << LEVELS)) * (self._cfg.flow @ za)
        np.dot(self._cfg.obs, za, out=self._a[3])
        self._obs = self._a[3].tolist()

    def _transition(self, events: set[int]) -> None:
        """The contacts `events` (and any other at its limit) change state at the current state: a
        sliding one stops, has its velocity set to zero, and sticks if the holding force is within
        its static level, else slides the other way; a stuck one slides in the direction of its
        holding force."""
        nc = self._nc
        z = self._a[1]
        stopping = [i for i in range(nc) if self._sign[i] and (
            i in events or self._sign[i] * z[self._vel_index[i]] <= 0.0)]
        for i in stopping:
            v = float(z[self._vel_index[i]])
            self._energy[3] += 0.5 * v * v / self._inv_m[i]
            z[self._vel_index[i]] = 0.0
        hold = (self._hold @ z).tolist()
        for i in range(nc):
            f = hold[i]
            if i in stopping:
                self._sign[i] = 0 if abs(f) <= self._fs[i] else (1 if f > 0 else -1)
            elif self._sign[i] == 0 and (i in events or abs(f) > self._fs[i]):
                self._sign[i] = 1 if f > 0 else -1
            else:
                continue
            z[FRICTION0 + i] = -self._sign[i] * self._fk[i]
        self._b[1][FRICTION0:FRICTION0 + nc] = z[FRICTION0:FRICTION0 + nc]
        self._config_changed()
        np.dot(self._cfg.obs, z, out=self._a[3])
        self._obs = self._a[3].tolist()

    def _account(self, cfg: Configuration, level: int) -> None:
        """Energy terms of the piece from self._a (start) to self._b (end)."""
        za, zb = self._a[1], self._b[1]
        q_visc, q_in = cfg.energy(level)
        self._energy[0] += float(za @ q_in @ za)
        self._energy[1] += float(za @ q_visc @ za)
        for i in range(self._nc):
            if self._sign[i]:
                p = self._pos_index[i]
                self._energy[2] += self._fk[i] * abs(float(zb[p] - za[p]))

    # -- converters ---------------------------------------------------------------------------
    def _saturate(self, drive_v: float) -> float:
        """The drive clipped to the DAC's +-range, V; PlantError if it is not finite."""
        if not math.isfinite(drive_v):
            raise PlantError(f"drive_v: expected a finite value, got {drive_v!r}")
        return self._dac_range if drive_v > 0 else -self._dac_range

    # -- read-only true state (for tests and studies) ------------------------------------------
    @property
    def time_s(self) -> float:
        """Time since the last reset, s."""
        return self._cycles * self.cycle_s

    @property
    def event_cycles(self) -> int:
        """Cycles since the last reset that took the event path (a contact changed state, or a
        sign of it was checked in pieces)."""
        return self._event_cycles

    @property
    def stick_configurations(self) -> int:
        """Stick configurations met so far (the matrices of each are cached)."""
        return self._disc.n_configurations

    @property
    def drive_v(self) -> float:
        """The drive the amplifier received in the last cycle (after the DAC), V."""
        return self._u0

    @property
    def ambient_n(self) -> float:
        """The ambient force on the driven mass in the last cycle, N."""
        return self._ambient_n

    @property
    def assembly(self) -> Assembly:
        """The assembled linear system (structure + exciter) the plant steps."""
        return self._asm

    @property
    def true_force_n(self) -> float:
        """The exciter's force on the driven mass at the end of the last cycle (no sensor), N."""
        return self._true_force

    @property
    def labels(self) -> tuple[str, ...]:
        """Names of the DOFs: structure masses, detached members, then `actuator`."""
        return self._asm.labels

    @property
    def displacements_m(self) -> NDArray[np.float64]:
        """True displacement of every DOF (see `labels`), m (a copy)."""
        p = self._asm.pos(0)
        return self._a[1][p:p + self._asm.n_dof].copy()

    @property
    def velocities_m_s(self) -> NDArray[np.float64]:
        """True velocity of every DOF, m/s (a copy)."""
        v = self._asm.vel(0)
        return self._a[1][v:v + self._asm.n_dof].copy()

    def state_of(self, dof: int) -> tuple[float, float]:
        """True displacement (m) and velocity (m/s) of DOF `dof` (see `labels`)."""
        z, asm = self._a[1], self._asm
        return float(z[asm.pos(dof)]), float(z[asm.vel(dof)])

    def state_index(self, dof: int) -> tuple[int, int]:
        """Where DOF `dof`'s displacement and velocity sit in `state` (fixed for the plant)."""
        return self._asm.pos(dof), self._asm.vel(dof)

    @property
    def state(self) -> NDArray[np.float64]:
        """The current state vector (no copy: read it before the next `step`, never write)."""
        return self._a[1]

    @property
    def contacts(self) -> tuple[tuple[str, ...], ...]:
        """The joints on each contact DOF (joints on one mass act as one contact)."""
        return tuple(c.names for c in self._asm.contacts)

    @property
    def friction_levels_n(self) -> tuple[tuple[float, float], ...]:
        """(static, kinetic) level of each contact in this run (with the seed's scatter), N."""
        return tuple(zip(self._fs, self._fk, strict=True))

    @property
    def stuck(self) -> tuple[bool, ...]:
        """Whether each contact sticks now."""
        return self._cfg.stuck

    @property
    def energy(self) -> EnergyTerms:
        """Energy terms since the last reset; needs `track_energy=True`."""
        if not self._track:
            raise PlantError("energy: expected a plant built with track_energy=True, got False")
        e = self._energy
        return EnergyTerms(e[0], e[1], e[2], e[3],
                           self._asm.stored_energy(self._a[1]))
