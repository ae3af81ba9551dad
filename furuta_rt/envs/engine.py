"""N environments of one task over the C core (csrc/vecenv.c), shared by the
single environment (N = 1) and the vector environment.

It holds what both need: the config, the tick count of a control period,
the C object and its output rows as a numpy view, each environment's random
generator, and the start and plant draw of a reset.  Each environment draws
its start and then its plant from its own generator, in that order, so the
vector environment's environment i and a single environment seeded alike
draw the same numbers.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any, Dict, Optional, Union

import numpy as np

from furuta_rt import controllers
from furuta_rt.config import ConfigError
from furuta_rt.core import RECORD_DTYPE, CoreError, check, ffi, lib, trip_name

from . import tasks
from .config import (
    Config,
    Overrides,
    Plant,
    SpecTemplate,
    assignments,
    load,
    nominal_plant,
    ticks_per_step,
)
from .randomize import Randomizer

#: the paper's three controllers, which ArmTracking can run under the action
PAPER_KINDS = controllers.PAPER_KINDS


def _out_dtype() -> np.dtype:
    """The numpy dtype of ``fr_venv_out``, laid out from cffi's offsets."""
    shapes = {"q_m": ("f8", 2), "dq": ("f8", 2), "x": ("f8", 4)}
    u4 = {"state", "trip_cause", "ticks", "flags", "truncated", "_pad"}
    names = [name for name, _ in ffi.typeof("fr_venv_out").fields]
    formats: list = [shapes.get(n, "u4" if n in u4 else "f8") for n in names]
    return np.dtype(
        {
            "names": names,
            "formats": formats,
            "offsets": [ffi.offsetof("fr_venv_out", n) for n in names],
            "itemsize": ffi.sizeof("fr_venv_out"),
        }
    )


OUT_DTYPE = _out_dtype()
#: the observation is the first doubles of an output row, in this order
OBS_COLUMNS = ("q_m", "q_m", "dq", "dq", "qd1", "dqd1")
if [ffi.offsetof("fr_venv_out", n) for n in ("q_m", "dq", "qd1", "dqd1")] != [0, 16, 32, 40] or (
    OUT_DTYPE.itemsize % 8
):
    raise ImportError("furuta_rt.envs: fr_venv_out in csrc/vecenv.h is not the layout expected")
#: the end of an episode: its trajectory time reached episode_s to within this
TIME_TOL_S = 1e-9


class _Rngs(list):
    """Each environment's generator; ``changed`` once one is replaced."""

    changed = True

    def __setitem__(self, i: Any, rng: Any) -> None:
        super().__setitem__(i, rng)
        self.changed = True


def _free(ptr: Any) -> None:
    lib.fr_venv_free(ptr)


class Engine:
    def __init__(
        self,
        task: tasks.Task,
        num_envs: int,
        config: Union[None, str, Any] = None,
        overrides: Overrides = None,
        control_period_s: float = 0.01,
        randomize: Any = None,
        controller: Optional[str] = None,
        episode_s: Optional[float] = None,
        record: bool = False,
    ) -> None:
        if controller is not None:
            if not task.tracking:
                raise ConfigError(
                    "controller", controller, f"None for {task.name} (ArmTracking only)"
                )
            if controller not in PAPER_KINDS:
                raise ConfigError(
                    "controller", controller, "None or one of " + ", ".join(PAPER_KINDS)
                )
            overrides = [*assignments(overrides), f"controller.kind={controller}"]
        self.cfg: Config = load(config, overrides)
        if controller is not None:
            from furuta_rt.engine.checks import require_valid

            require_valid(self.cfg, str(config or "<defaults>"))
        self.task = task
        self.n = int(num_envs)
        if self.n < 1:
            raise ConfigError("num_envs", num_envs, "an integer >= 1")
        self.ticks = ticks_per_step(self.cfg, control_period_s)
        self.tick_s = float(self.cfg.loop.period_s)
        self.control_period_s = self.ticks * self.tick_s
        if episode_s is None:
            episode_s = float(self.cfg.experiment.duration_s) if task.tracking else task.episode_s
        if not (isinstance(episode_s, (int, float)) and math.isfinite(episode_s) and episode_s > 0):
            raise ConfigError("episode_s", episode_s, "a positive number of seconds")
        self.episode_s = float(episode_s)
        self.template = SpecTemplate(
            self.cfg, controller, task.q2_limit, self.episode_s, tasks.REWARD_W[task.name]
        )
        self.tau_max_nm = self.template.tau_max_nm
        self.randomizer = Randomizer(randomize, self.cfg)
        self.nominal = nominal_plant(self.cfg)
        self.start = tasks.Start(task, self.cfg)
        p = ffi.new("fr_venv **")
        check(lib.fr_venv_new(self.n, self.ticks, p), "fr_venv_new")
        self._v = ffi.gc(p[0], _free)
        self._out_c = ffi.new("fr_venv_out[]", self.n)
        self.out = np.frombuffer(ffi.buffer(self._out_c), dtype=OUT_DTYPE)
        self._act_c = ffi.new("double[]", self.n)
        self.act = np.frombuffer(ffi.buffer(self._act_c), dtype=np.float64)
        self._mask_c = ffi.new("uint8_t[]", self.n)
        self.mask = np.frombuffer(ffi.buffer(self._mask_c), dtype=np.uint8)
        self._spec = ffi.new("fr_venv_spec *")
        self._idx_c = ffi.new("int[]", self.n)
        self._idx_buf = np.frombuffer(ffi.buffer(self._idx_c), dtype=np.intc)
        self._x0_c = ffi.new("double[]", 4 * self.n)
        self._u_buf = np.zeros((self.n, 4))
        self._x0_buf = np.frombuffer(ffi.buffer(self._x0_c), dtype=np.float64).reshape(self.n, 4)
        self.recs: Optional[np.ndarray] = None
        self._recs_ptr: Any = ffi.NULL
        if record:
            self.recs = np.zeros(self.n * self.ticks, dtype=RECORD_DTYPE)
            self._recs_ptr = ffi.cast("fr_record *", ffi.from_buffer(self.recs))
        self._rec1 = np.zeros(1, dtype=RECORD_DTYPE)
        self._rec1_ptr = ffi.cast("fr_record *", ffi.from_buffer(self._rec1))
        self.rngs: _Rngs = _Rngs(np.random.default_rng() for _ in range(self.n))
        # each generator's bit generator for fr_venv_reset_drawn (refreshed
        # when a generator is replaced: _Rngs marks it)
        self._bg_state_c = ffi.new("void *[]", self.n)
        self._bg_next_c = ffi.new("void *[]", self.n)
        self._lo_c = ffi.new("double[4]", list(self.start.lo))
        self._span_c = ffi.new("double[4]", list(self.start.span))
        self._m_c = ffi.new("int *")
        self._auto_args: Optional[tuple] = None  # fr_venv_step_auto's, made once
        self.plants: list = [self.nominal] * self.n
        #: what each environment's last reset drew, as arrays (the vector info)
        self.drawn: Dict[str, np.ndarray] = {
            k: np.zeros((self.n, *np.shape(v))) for k, v in self.nominal.as_info().items()
        }

    def draw(self, i: int) -> Plant:
        rng = self.rngs[i]
        x0 = self.start.draw(rng)
        if self.randomizer.active:
            return self.randomizer.draw(rng, self.nominal, x0)
        n = self.nominal
        return Plant(n.theta, n.beta, n.counts_per_rev, 0, 1.0, 0.0, x0)

    def reset(self, i: int) -> Plant:
        """Start environment i anew: out[i] gets its first observation (and
        self.first_record its reset tick's record)."""
        plant = self.draw(i)
        self.template.fill(self._spec, plant)
        rc = lib.fr_venv_reset(self._v, i, self._spec, self._out_c + i, self._rec1_ptr)
        if rc != lib.FR_OK:
            raise CoreError(
                "fr_venv_reset",
                rc,
                "the drawn plant or the config's loop was refused: " + repr(plant),
            )
        self.plants[i] = plant
        d = self.drawn
        d["theta"][i] = plant.theta
        d["beta"][i] = plant.beta
        d["counts_per_rev"][i] = plant.counts_per_rev
        d["delay_ticks"][i] = plant.delay_ticks
        d["torque_gain"][i] = plant.torque_gain
        d["torque_offset_nm"][i] = plant.torque_offset_nm
        d["initial_state"][i] = plant.x0
        return plant

    def reset_many(self, idx: np.ndarray) -> None:
        """Start the environments ``idx`` anew, as :meth:`reset` each (the
        same draws, in the same order), in one C call when nothing is
        randomised but the start."""
        if self.randomizer.active or self.start.fixed:
            for i in idx:
                self.reset(int(i))
            return
        m = len(idx)
        self._idx_buf[:m] = idx
        if self.rngs.changed and not self._bind_bit_generators():
            u = self._u_buf[:m]
            for k, i in enumerate(idx):  # each environment's generator, as draw()
                self.rngs[i].random(out=u[k])
            self._x0_buf[:m] = self.start.lo + self.start.span * u  # draw()'s arithmetic
            rc = lib.fr_venv_reset_many(
                self._v, m, self._idx_c, self.template.spec, self._x0_c, self._out_c
            )
        else:  # the same draws, in C (the Python share of a vector step, #25)
            rc = lib.fr_venv_reset_drawn(
                self._v,
                m,
                self._idx_c,
                self.template.spec,
                self._bg_state_c,
                self._bg_next_c,
                self._lo_c,
                self._span_c,
                self._x0_c,
                self._out_c,
            )
        if rc != lib.FR_OK:
            raise CoreError("fr_venv_reset_many", rc, "the config's loop or plant was refused")
        self.drawn["initial_state"][idx] = self._x0_buf[:m]

    def _bind_bit_generators(self) -> bool:
        """Point fr_venv_reset_drawn at each environment's bit generator
        (numpy's ctypes interface: its state and next_double, what
        Generator.random calls per number); False if one has none (the
        Python draw then)."""
        try:
            for i, rng in enumerate(self.rngs):
                ct = rng.bit_generator.ctypes
                self._bg_state_c[i] = ffi.cast("void *", ct.state_address)
                self._bg_next_c[i] = ffi.cast(
                    "void *", ctypes.cast(ct.next_double, ctypes.c_void_p).value
                )
        except (AttributeError, TypeError):
            return False
        self.rngs.changed = False
        return True

    def step_auto(self, needs_reset_c: Any, term_c: Any, trunc_c: Any) -> int:
        """One vector step with its autoreset in one C call
        (fr_venv_step_auto): the environments flagged in needs_reset_c reset
        (their starts drawn in C from their own generators), the others
        stepped with self.act; term_c, trunc_c get the ends.  Returns how
        many reset (their indexes: self.reset_idx[:m]); -1 when a generator
        has no ctypes interface, or a reset draws more than the start
        (randomisation; a fixed start): then nothing was done, step as before."""
        if self.randomizer.active or self.start.fixed:
            return -1
        if self.rngs.changed and not self._bind_bit_generators():
            return -1
        m = self._m_c
        args = self._auto_args
        if args is None or args[2] is not needs_reset_c:
            args = self._auto_args = (
                self._v,
                self._act_c,
                needs_reset_c,
                self._mask_c,
                self._idx_c,
                m,
                self.template.spec,
                self._bg_state_c,
                self._bg_next_c,
                self._lo_c,
                self._span_c,
                self._x0_c,
                self._out_c,
                self._recs_ptr,
                term_c,
                trunc_c,
            )
        rc = lib.fr_venv_step_auto(*args)
        if rc != lib.FR_OK:
            check(rc, "fr_venv_step_auto")
        n = int(m[0])
        if n:
            self.drawn["initial_state"][self._idx_buf[:n]] = self._x0_buf[:n]
        return n

    @property
    def reset_idx(self) -> np.ndarray:
        return self._idx_buf

    def step(self, mask: Optional[np.ndarray] = None) -> None:
        """One step of the environments in ``mask`` (None: all) with the
        actions already in self.act."""
        if mask is None:
            check(
                lib.fr_venv_step(self._v, self._act_c, ffi.NULL, self._out_c, self._recs_ptr),
                "fr_venv_step",
            )
        else:
            self.mask[:] = mask
            check(
                lib.fr_venv_step(self._v, self._act_c, self._mask_c, self._out_c, self._recs_ptr),
                "fr_venv_step",
            )

    def state(self, i: int) -> np.ndarray:
        x = ffi.new("double[4]")
        check(lib.fr_venv_state(self._v, i, x, ffi.NULL), "fr_venv_state")
        return np.array(list(x))

    def env_records(self, i: int) -> np.ndarray:
        """The records of environment i's last step (a copy)."""
        assert self.recs is not None
        k = int(self.out["ticks"][i])
        return self.recs[i * self.ticks : i * self.ticks + k].copy()


_NAMES: Dict[int, str] = {}


def cause_name(cause: int) -> str:
    """The trip cause's name ("none" for 0)."""
    c = int(cause)
    if c not in _NAMES:
        _NAMES[c] = trip_name(c) if c else "none"
    return _NAMES[c]


#: cause_names' code for "no end" (its name is ""); the tick's causes are all
#: below it (fr_trip_name names 0..13), a code above it is "unknown"
NO_CAUSE = 255
_TABLE = np.array([cause_name(c) for c in range(NO_CAUSE)] + ["", "unknown"], dtype=object)


def cause_names(causes: np.ndarray) -> np.ndarray:
    """The names of an array of trip causes (NO_CAUSE: ""), as objects, by
    one table lookup."""
    return _TABLE.take(causes, mode="clip")


def plant_info(engine: Engine) -> Dict[str, Any]:
    """What was drawn for each environment, as arrays (the vector env's info):
    everything randomised, or the start alone when nothing else is."""
    if not engine.randomizer.active:
        return {"initial_state": engine.drawn["initial_state"].copy()}
    return {k: v.copy() for k, v in engine.drawn.items()}
