"""The Simulation's steppers: the Python loops (Gauss-Seidel, Jacobi) and the compiled kernel, two
interchangeable ways to run the same plan (the ports of :mod:`cosim.master.wiring`) between two step indices.

A mixin of :class:`cosim.master.simulation.Simulation`; it holds no state of its own.
"""
from __future__ import annotations

import contextlib
import ctypes
import logging
import signal
import threading
from typing import Any, List, Optional

import numpy as np

from cosim.errors import CosimError
from cosim.master.wiring import _Failed

__all__ = ["Stepping"]

_log = logging.getLogger(__name__)

#: the kernel returns to Python at least every this many steps (so that Ctrl-C is seen)
_KERNEL_CHUNK = 4096


@contextlib.contextmanager
def _interrupt_held():
    """Hold a Ctrl-C back until the block ends, then raise it (KeyboardInterrupt).

    The kernel's rows go to the observers one after the other; a Ctrl-C between two
    of them left the CSV a block of rows (4096) ahead of the in-memory record, and
    a report of "12489 rows" against a file of 16585. Held for one chunk of steps
    and its hand-over, every observer gets the whole block or none of it. Only where
    Python's own handler is in place (the main thread, SIGINT not taken over).
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


class Stepping:
    """Run steps ``k0 .. k1`` with the Python loop of a scheme or with the kernel."""

    # ------------------------------------------------------------------ stepping
    def _loop_gauss_seidel(self, k0: int, k1: int) -> None:
        bus, ports, hooks = self._bus, self._step_ports, self._step_hooks
        solvers = self._loop_solvers
        take, mul, add = bus.take, np.multiply, np.add
        a, b, den, h = self._a, self._b, self._den, self.step_size
        entries = [(p, p.real_in_src, p.real_in_buf, p.set_args, p.transform, p.disc_in,
                    p.instance.functions["fmi2SetReal"], p.instance.functions["fmi2DoStep"], p.comp,
                    p.instance.functions["fmi2GetReal"], p.get_args, p.disc_out) for p in ports]
        for k in range(k0, k1):
            t = (a + k * b) / den
            for p, src, buf, set_args, tr, disc_in, set_real, do_step, comp, get_real, get_args, disc_out in entries:
                if set_args is not None:
                    if src is not None:
                        take(src, out=buf, mode="clip")
                        if tr is not None:
                            mul(buf, tr[0], out=buf)
                            add(buf, tr[1], out=buf)
                    s = set_real(*set_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2SetReal", s, k)
                if disc_in is not None:
                    self._push_discrete(p, k)
                s = do_step(comp, t, h, 1)
                if s > 1:
                    raise _Failed(p.index, "fmi2DoStep", s, k)
                if get_args is not None:
                    s = get_real(*get_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2GetReal", s, k + 1)
                if disc_out is not None:
                    self._fetch_discrete(p, k + 1)
            k1_ = k + 1
            for solver in solvers:
                solver.solve(k1_)
            self._k = k1_
            t1 = (a + k1_ * b) / den
            for hook in hooks:
                hook(k1_, t1, bus)

    def _loop_jacobi(self, k0: int, k1: int) -> None:
        bus, ports, hooks = self._bus, self._step_ports, self._step_hooks
        solvers = self._loop_solvers
        take, mul, add = bus.take, np.multiply, np.add
        a, b, den, h = self._a, self._b, self._den, self.step_size
        inputs = [(p, p.real_in_src, p.real_in_buf, p.set_args, p.transform, p.disc_in,
                   p.instance.functions["fmi2SetReal"]) for p in ports]
        steps = [(p, p.instance.functions["fmi2DoStep"], p.comp) for p in ports]
        outputs = [(p, p.instance.functions["fmi2GetReal"], p.get_args, p.disc_out) for p in ports]
        for k in range(k0, k1):
            t = (a + k * b) / den
            for p, src, buf, set_args, tr, disc_in, set_real in inputs:
                if set_args is not None:
                    if src is not None:
                        take(src, out=buf, mode="clip")
                        if tr is not None:
                            mul(buf, tr[0], out=buf)
                            add(buf, tr[1], out=buf)
                    s = set_real(*set_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2SetReal", s, k)
                if disc_in is not None:
                    self._push_discrete(p, k)
            for p, do_step, comp in steps:
                s = do_step(comp, t, h, 1)
                if s > 1:
                    raise _Failed(p.index, "fmi2DoStep", s, k)
            for p, get_real, get_args, disc_out in outputs:
                if get_args is not None:
                    s = get_real(*get_args)
                    if s > 1:
                        raise _Failed(p.index, "fmi2GetReal", s, k + 1)
                if disc_out is not None:
                    self._fetch_discrete(p, k + 1)
            k1_ = k + 1
            for solver in solvers:
                solver.solve(k1_)
            self._k = k1_
            t1 = (a + k1_ * b) / den
            for hook in hooks:
                hook(k1_, t1, bus)

    # ------------------------------------------------------------------ the compiled kernel
    def _kernel_plan(self):
        """The compiled kernel's plan, built on first use, or None: the Python loop steps.

        Decided once per instantiation (not on every :meth:`advance`: a caller stepping one
        step at a time pays for it once)."""
        if self._plan is not None or self._kernel_decided:
            return self._plan
        import cosim.master.kernel as sk

        reason = None
        if self._kernel_option is False:
            reason = "Simulation(kernel=False)"
        elif self._loop_solvers:
            reason = (f"the system has {len(self._loop_solvers)} algebraic loop(s) to solve by iteration "
                      "(the kernel does not iterate; algebraic_loops='delay' breaks them by a one-step delay)")
        elif self._kernel_option is None and not sk.kernel_enabled():
            reason = "STEWART_COSIM_KERNEL=0 in the environment"
        else:
            for p in self._ports.values():
                fns = [p.instance.functions.get(f) for f in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")]
                if getattr(p.instance, "native_pointers", True) is False or \
                        not all(isinstance(f, ctypes._CFuncPtr) for f in fns):
                    reason = f"component {p.instance.name!r} has no native FMI functions to call"
                    break
        if reason is None:
            try:
                lib = sk.load_kernel()
            except sk.KernelUnavailable as e:
                reason = str(e)
        if reason is not None:
            if self._kernel_option is True:
                raise CosimError(f"Simulation(kernel=True), but the compiled stepping kernel cannot be used: {reason}")
            _log.info("stepping in Python: %s", reason)
            self.kernel_refusal = reason
            self._kernel_decided = True
            return None
        self.kernel_refusal = None
        self._plan = self._build_plan(sk)
        self._sk_run = lib.sk_run
        return self._plan

    def _build_plan(self, sk):
        """Translate the ports (:meth:`_build_ports`) into the kernel's C structures."""
        bus = self._bus
        base = bus.ctypes.data
        keep: List[Any] = []  # every buffer the plan points into, alive as long as the plan

        def addr(obj) -> Optional[int]:
            if obj is None:
                return None
            keep.append(obj)
            if isinstance(obj, np.ndarray):
                return obj.ctypes.data
            return ctypes.cast(obj, ctypes.c_void_p).value

        def fn(f) -> int:
            return ctypes.cast(f, ctypes.c_void_p).value

        def slot(pointer) -> int:
            return (ctypes.cast(pointer, ctypes.c_void_p).value - base) // 8

        ports = (sk.SkPort * len(self._step_ports))()
        for q, p in zip(ports, self._step_ports):
            f = p.instance.functions
            q.index, q.component = p.index, p.comp.value
            q.set_real, q.get_real, q.do_step = fn(f["fmi2SetReal"]), fn(f["fmi2GetReal"]), fn(f["fmi2DoStep"])
            if p.set_args is not None:
                q.n_in, q.in_vr = p.real_in_n, addr(p.real_in_vr)
                if p.real_in_src is None:
                    q.in_offset = slot(p.real_in_ptr)
                else:
                    src = np.ascontiguousarray(p.real_in_src, dtype=np.intp)
                    q.in_src, q.in_buf = addr(src), addr(p.real_in_buf)
                    if p.transform is not None:
                        q.factor = addr(np.ascontiguousarray(p.transform[0], dtype=np.float64))
                        q.offset = addr(np.ascontiguousarray(p.transform[1], dtype=np.float64))
            if p.get_args is not None:
                q.n_out, q.out_vr, q.out_offset = p.real_out_n, addr(p.real_out_vr), slot(p.real_out_ptr)
            if p.disc_in is not None:
                d = (sk.SkDiscrete * len(p.disc_in))()
                for e, (t, src, _fbuf, ibuf, args) in zip(d, p.disc_in):
                    src = np.ascontiguousarray(src, dtype=np.intp)
                    e.set, e.boolean, e.n = fn(f[f"fmi2Set{t}"]), int(t == "Boolean"), args[2]
                    e.vr, e.src, e.buf = addr(args[1]), addr(src), addr(ibuf)
                keep.append(d)
                q.n_disc_in, q.disc_in = len(p.disc_in), d
            if p.disc_out is not None:
                d = (sk.SkDiscrete * len(p.disc_out))()
                for e, (t, ibuf, view, args) in zip(d, p.disc_out):
                    e.get, e.boolean, e.n = fn(f[f"fmi2Get{t}"]), int(t == "Boolean"), args[2]
                    e.vr, e.buf, e.offset = addr(args[1]), addr(ibuf), (view.ctypes.data - base) // 8
                keep.append(d)
                q.n_disc_out, q.disc_out = len(p.disc_out), d
        plan = sk.SkPlan()
        plan.version, plan.jacobi = sk.VERSION, int(self.scheme == "jacobi")
        plan.n_ports, plan.ports, plan.bus, plan.n_bus = len(ports), ports, base, len(bus)
        plan.h, plan.a, plan.b, plan.den = self.step_size, 0, 0, 1
        keep.append(ports)
        self._plan_keep = keep
        # observers see the bus after their steps: rows of it, handed over in blocks
        rows = max(16, min(4096, (1 << 19) // max(len(bus), 1)))
        self._record = np.zeros((rows, len(bus)))
        self._record_k = np.zeros(rows, dtype=np.int64)
        self._record_t = np.zeros(rows)
        plan.record, plan.record_k, plan.record_t = (self._record.ctypes.data, self._record_k.ctypes.data,
                                                     self._record_t.ctypes.data)
        return plan

    def _loop_kernel(self, k0: int, k1: int) -> None:
        from cosim.master.kernel import FUNCTIONS, exact_time_grid, stride_of

        plan, run, observers = self._plan, self._sk_run, self._hook_observers
        plan.stride = stride_of(observers)
        # a durable recorder writes each row as its step completes (a crash of the process keeps it):
        # the kernel then hands over every recorded row at once, not in blocks
        durable = any(getattr(o, "durable", False) for o in observers)
        plan.record_rows = (1 if durable else len(self._record)) if observers else 0
        ref = ctypes.byref(plan)
        a, b, den = self._a, self._b, self._den
        exact = exact_time_grid(a, b, den, k1)
        if exact:
            plan.a, plan.b, plan.den, plan.times = a, b, den, None
        k = k0
        while k < k1:
            k_end = min(k1, k + _KERNEL_CHUNK)  # back in Python at least this often (KeyboardInterrupt)
            if not exact:
                times = np.array([(a + j * b) / den for j in range(k, k_end + 1)])
                plan.times = times.ctypes.data
            with _interrupt_held():  # the chunk's steps reach every observer, or Ctrl-C came before them
                reached = run(ref, k, k_end)
                self._k = reached
                n = plan.rows
                if n:
                    ks, ts, rows = self._record_k[:n], self._record_t[:n], self._record[:n]
                    for o in observers:
                        o.steps_complete(ks, ts, rows)
            if plan.fail_port >= 0:
                raise _Failed(plan.fail_port, FUNCTIONS.get(plan.fail_function, "fmi2?"), plan.fail_status,
                              plan.fail_k)
            k = reached
