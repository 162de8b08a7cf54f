"""pythonfmu slave of the base-motion excitation (FMI 2.0 co-simulation).

A thin adapter: it declares the variables of ``fmus/INTERFACE.md`` ("Excitation:
BaseExcitation") and the signal parameters, builds one :mod:`stewart_excitation`
signal at initialization and, in each step, writes that signal's exact value and
first four time derivatives at the end of the step into ``base.pose[axis]``,
``base.velocity[axis]``, ``base.acceleration[axis]``, ``base.jerk[axis]`` and
``base.snap[axis]`` (the plant's fourth-order Taylor hold takes all five). Every
other axis holds ``offset[i]`` with zero derivatives. There are no inputs.

See ``fmus/excitation/README.md``.
"""
from __future__ import annotations



from stewart_slavekit import ArraySlave, POSE_UNITS, VEL_UNITS, ACC_UNITS, JERK_UNITS, SNAP_UNITS
from stewart_excitation.errors import ParameterError
from stewart_excitation.factory import SIGNALS, make_signal

AXIS_UNIT = "in the unit of base.pose[axis]: m for axis 1-3, rad for axis 4-6"

#: signal kind -> {constructor argument: FMU variable}
ARGUMENTS = {
    "none": {},
    "sine": {"amplitude": "amplitude", "frequency": "frequency", "phase": "phase", "start": "start_time"},
    "pulse": {"amplitude": "amplitude", "width": "pulse.width", "start": "start_time", "edge": "pulse.edge"},
    "sweep": {"amplitude": "amplitude", "w_start": "sweep.w_start", "w_stop": "sweep.w_stop",
              "duration": "sweep.duration", "law": "sweep.law", "start": "start_time"},
    "random": {"rms": "random.rms", "w_min": "random.w_min", "w_max": "random.w_max", "n_lines": "random.lines",
               "seed": "random.seed", "spacing": "random.spacing", "period": "random.period", "start": "start_time"},
}


class BaseExcitation(ArraySlave):
    author = "stewart-cosim"
    description = ("Base-motion source for the Stewart platform: sine, pulse, sweep or seeded random multisine on one "
                   "axis of the base pose, with its exact first four time derivatives")
    version = "0.1.0"
    default_step_size = 5e-4

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # --- outputs
        self.s_pose = self.real_vector("base.pose", 6, "output", 0.0, POSE_UNITS,
                                       "Base displacement from home: position in O, Cardan angles")
        self.s_vel = self.real_vector("base.velocity", 6, "output", 0.0, VEL_UNITS, "Time derivative of base.pose")
        self.s_acc = self.real_vector("base.acceleration", 6, "output", 0.0, ACC_UNITS,
                                      "Second time derivative of base.pose")
        self.s_jerk = self.real_vector("base.jerk", 6, "output", 0.0, JERK_UNITS, "Third time derivative of base.pose")
        self.s_snap = self.real_vector("base.snap", 6, "output", 0.0, SNAP_UNITS, "Fourth time derivative of base.pose")
        self.y_slice = slice(self.s_pose.start, self.s_snap.stop)
        # --- parameters
        self.string("signal", "none", "Signal kind: none, sine, pulse, sweep or random (multisine)")
        self.integer("axis", 1, "Excited component of base.pose, 1..6 (x, y, z, roll, pitch, yaw)")
        self.real("amplitude", "parameter", 1e-4, "1",
                  f"Amplitude of sine and sweep, height of the pulse, {AXIS_UNIT} "
                  "(no FMI unit: it depends on axis)")
        self.real_vector("offset", 6, "parameter", 0.0, POSE_UNITS, "Constant base pose added to the signal")
        self.real("frequency", "parameter", 60.6, "rad/s", "Sine frequency", min=0.0)
        self.real("phase", "parameter", 0.0, "rad", "Sine phase at start_time")
        self.real("start_time", "parameter", 0.0, "s",
                  "Time the signal starts (sine, sweep, random) or the pulse begins to rise; zero before")
        self.real("pulse.width", "parameter", 1e-3, "s", "Pulse width (between half-amplitude points), > 0")
        self.real("pulse.edge", "parameter", 0.0, "s",
                  "Duration of each smooth (C4) edge ramp, 0 <= edge <= width; 0: ideal rectangle "
                  "(its derivatives reported as 0)", min=0.0)
        self.real("sweep.w_start", "parameter", 1.0, "rad/s", "Sweep frequency at start_time")
        self.real("sweep.w_stop", "parameter", 1000.0, "rad/s", "Sweep frequency at start_time + sweep.duration")
        self.real("sweep.duration", "parameter", 10.0, "s", "Sweep duration, > 0; the output is zero afterwards")
        self.string("sweep.law", "log", "Sweep law: log (exponential, equal time per decade) or linear")
        self.real("random.rms", "parameter", 1e-5, "1",
                  f"RMS of the multisine over a period, {AXIS_UNIT} (no FMI unit: it depends on axis)", min=0.0)
        self.real("random.w_min", "parameter", 10.0, "rad/s", "Lowest multisine line, > 0")
        self.real("random.w_max", "parameter", 1000.0, "rad/s", "Upper edge of the multisine band, >= random.w_min")
        self.integer("random.lines", 100, "Number of multisine lines, >= 1")
        self.integer("random.seed", 1, "Seed of the random phases, 0..2147483647")
        self.string("random.spacing", "log", "Multisine line placement: log or linear")
        self.real("random.period", "parameter", 0.0, "s",
                  "Multisine period (sets the line grid 2 pi/period); 0: automatic", min=0.0)
        self.finalize()
        self.p_slice = slice(self.y_slice.stop, self.values.size)  # every Real parameter
        # --- model structure: no inputs; in initialization mode every output follows from the parameters
        params = [n for n, vr in self._names.items() if self.vars[vr].causality.name == "parameter"]
        self.initial_dependencies = {n: params for n in self.names_in(self.y_slice)}
        self.t0 = 0.0
        self.signal = None
        self._key = None

    # ------------------------------------------------------------------ signal
    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t0 = float(start_time)

    def _build(self):
        """The signal of the current parameters (cached), or raise after logging."""
        v = self.values
        key = (v[self.p_slice].tobytes(), tuple(sorted(self._other.items())))
        if key == self._key:
            return self.signal
        try:
            axis = self.other("axis")
            if isinstance(axis, bool) or not isinstance(axis, int) or not 1 <= axis <= 6:
                raise ParameterError("axis", axis, "must be an integer in 1..6")
            name = self.first_nonfinite(self.p_slice)
            if name is not None:
                raise ParameterError(name, float(v[self.pos(name)]), "must be finite")
            kind = self.other("signal")
            if kind not in SIGNALS:
                raise ParameterError("signal", kind, "must be one of " + ", ".join(SIGNALS))
            args = {}
            for arg, var in ARGUMENTS[kind].items():
                x = v[self.pos(var)] if self._is_real[self.vr(var)] else self.other(var)
                args[arg] = float(x) if self._is_real[self.vr(var)] else x
            if kind == "random":
                if args["period"] < 0.0:
                    raise ParameterError("random.period", args["period"], "must be > 0, or 0 for automatic")
                if args["period"] == 0.0:
                    args["period"] = None
            try:
                signal = make_signal(kind, **args)
            except ParameterError as e:
                var = ARGUMENTS[kind].get(e.name, e.name)
                raise ParameterError(var, e.value, e.valid) from None
        except ParameterError as e:
            self.refuse(ParameterError(e.name, e.value, f"{e.valid} (signal = {self.other('signal')!r})"))
        self.signal, self._key = signal, key
        self.axis = axis
        self._derivatives = signal.derivatives
        # the axis's five outputs are 6 positions apart: a strided view writes them at once
        self._out = v[self.s_pose.start + axis - 1:self.s_snap.stop:6]
        assert self._out.size == 5
        self._offset = float(v[self.pos(f"offset[{axis}]")])
        return signal

    def _write(self, t: float):
        self._out[:] = self._derivatives(t)
        self._out[0] += self._offset

    def update_initial_outputs(self):
        self._build()
        v = self.values
        v[self.y_slice] = 0.0
        v[self.s_pose] = v[self.pos("offset[1]"):self.pos("offset[6]") + 1]
        self._write(self.t0)

    def initialize(self):
        self.update_initial_outputs()

    # ------------------------------------------------------------------ stepping
    def step(self, t, h):
        self._write(t + h)  # outputs are the exact values at the end of the step
        return None

    # ------------------------------------------------------------------ FMU state
    # outputs and parameters live in self.values and self._other and are saved with
    # them; the start time is the only other state; the signal is rebuilt from the
    # restored parameters.
    def internal_state(self):
        return {"t0": self.t0}

    def restore_internal_state(self, state):
        self.t0 = float(state.get("t0", 0.0))
        if self.initialized:
            self._key = None
            self._build()
