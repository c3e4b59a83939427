"""The coupled system one call of :func:`moto_cosim.master.simulate` prepares.

:class:`_Run` holds everything prepared for a run of a resolved system
(:class:`moto_cosim.system.ResolvedSystem`): its dependency graph
(:func:`moto_cosim.graph.analyse`), the recorded columns, the instances
(:mod:`moto_cosim.instances`), the transfers of values along the connections
(:class:`_Transfer`: one raw get + set per source, destination and type, in
dependency order; fixed-point iteration of algebraic loops), the
preallocated records, and the FMU states for a rollback. The loops of the
coupling schemes that drive it are in :mod:`moto_cosim.master`.
"""

import ctypes

import numpy as np

from moto_cosim.errors import AlgebraicLoopError
from moto_cosim.graph import analyse
from moto_cosim.instances import _TYPES, _buffer, _Instance, _Stop, _vr_array
from moto_cosim.result import Column

__all__ = []


class _Run:
    """Everything prepared for one call of :func:`simulate`."""

    def __init__(self, resolved, outputs, loop_tolerance, loop_max_iterations):
        self.resolved = resolved
        self.names = list(resolved.components)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.loop_tolerance = loop_tolerance
        self.loop_max_iterations = loop_max_iterations
        self.instances = []
        self.nrows = 0
        self.loop_iterations = 0
        self._analyse()
        self._columns(outputs)

    # -- structure -------------------------------------------------------

    def _analyse(self):
        """Feedthrough graph, its topological order and the algebraic loops."""
        g = analyse(self.resolved)
        self.feedthrough = g.feedthrough
        self.loops = g.loops
        self.connected_inputs = g.connected_inputs
        self.transfer_level = g.transfer_level
        self.step_order = g.step_order

    def _columns(self, outputs):
        rs = self.resolved
        if outputs is None:
            chosen = [(name, v) for name, rc in rs.components.items() for v in rc.outputs
                      if v.type != "String"]
        else:
            if isinstance(outputs, str):
                outputs = [outputs]
            wanted = []
            problems = []
            for item in outputs:
                if not isinstance(item, str) or "." not in item:
                    problems.append("output %r must be written 'component.variable'" % (item,))
                    continue
                cname, vname = item.split(".", 1)
                rc = rs.components.get(cname)
                if rc is None:
                    problems.append("output %r: no component named %r" % (item, cname))
                    continue
                var = rc.variables.get(vname)
                if var is None:
                    problems.append("output %r: component %r has no variable %r"
                                    % (item, cname, vname))
                    continue
                if var.type == "String":
                    problems.append("output %r: String variables cannot be recorded" % item)
                    continue
                wanted.append((cname, vname))
            if problems:
                raise ValueError("; ".join(problems))
            wanted = set(wanted)
            chosen = [(name, v) for name, rc in rs.components.items()
                      for v in rc.md.modelVariables if (name, v.name) in wanted]
        self.recorded = chosen
        cols = {"time": Column("time", None, None, "s", "simulation time", "independent",
                               "Real")}
        for name, v in chosen:
            key = "%s.%s" % (name, v.name)
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None and
                              v.declaredType.unit else "")
            cols[key] = Column(key, name, v.name, unit or "", v.description or "",
                               v.causality, v.type)
        self.column_info = cols

    # -- set-up ------------------------------------------------------------

    def instantiate(self, log_on, cache=None):
        self.cache = cache
        for i, name in enumerate(self.names):
            rc = self.resolved.components[name]
            self.instances.append(None)
            inst = None if cache is None else cache._take(rc, log_on)
            if inst is None:
                if rc.md.fmiVersion.startswith("3"):
                    from moto_cosim.instances3 import _Instance3

                    inst = _Instance3(i, rc, log_on)
                else:
                    inst = _Instance(i, rc, log_on)
                inst.cache_key = None if cache is None else cache._key(rc, log_on)
            else:
                inst.reuse(i, rc)
            self.instances[i] = inst

    def set_parameters(self, t0, stop):
        for inst in self.instances:
            inst.call("setupExperiment", None, t0, stop, t=t0)
            for var, value in inst.rc.parameters:
                setter = {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
                          "Boolean": "setBoolean", "String": "setString"}[var.type]
                inst.call(setter, [var.valueReference], [value], t=t0)

    def prepare(self):
        """Transfers, recorders and step lists (after instantiation)."""
        rs = self.resolved
        inst = {i.name: i for i in self.instances}
        # transfers grouped per (level, source, destination, type): one get + one set each
        groups = {}
        for rconn, lv in zip(rs.connections, self.transfer_level):
            vtype = "Integer" if rconn.start_variable.type == "Enumeration" else \
                rconn.start_variable.type
            key = (lv, rconn.start.name, rconn.end.name, vtype)
            groups.setdefault(key, []).append(rconn)
        self.transfers = []
        for key in sorted(groups, key=lambda k: (k[0], self.index[k[1]], self.index[k[2]])):
            lv, sname, dname, vtype = key
            conns = groups[key]
            n = len(conns)
            src, dst = inst[sname], inst[dname]
            svr = _vr_array([c.start_variable.valueReference for c in conns])
            dvr = _vr_array([c.end_variable.valueReference for c in conns])
            buf = _buffer(_TYPES[vtype][0], n)
            self.transfers.append(_Transfer(lv, src, dst, vtype, n, svr, dvr, buf,
                                            [c.connection for c in conns]))
        # record plan: per component and type, contiguous columns
        self.real_cols = []
        self.int_cols = []
        plan = {}
        for name, var in self.recorded:
            vtype = "Integer" if var.type == "Enumeration" else var.type
            plan.setdefault((name, vtype), []).append(var)
        self.record_plan = []
        for (name, vtype), variables in plan.items():
            kind = "Real" if vtype == "Real" else "Int"
            target = self.real_cols if kind == "Real" else self.int_cols
            offset = len(target)
            target.extend("%s.%s" % (name, v.name) for v in variables)
            vrs = _vr_array([v.valueReference for v in variables])
            self.record_plan.append((inst[name], kind, vtype, vrs, len(variables), offset))
        self.n_real = len(self.real_cols)
        self.n_int = len(self.int_cols)

    def allocate(self, rows):
        self.capacity = rows
        self.time_rec = np.empty(rows)
        self.real_rec = np.zeros((rows, max(self.n_real, 1)))
        self.int_rec = np.zeros((rows, max(self.n_int, 1)), dtype=np.int32)
        self._addresses()

    def grow(self):
        rows = 2 * self.capacity
        for attr in ("time_rec", "real_rec", "int_rec"):
            old = getattr(self, attr)
            new = np.zeros((rows,) + old.shape[1:], dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, attr, new)
        self.capacity = rows
        self._addresses()

    def _addresses(self):
        self.record_ops = []
        for inst, kind, vtype, vrs, n, offset in self.record_plan:
            if kind == "Real":
                base = self.real_rec.ctypes.data + 8 * offset
                stride = 8 * self.real_rec.shape[1]
            else:
                base = self.int_rec.ctypes.data + 4 * offset
                stride = 4 * self.int_rec.shape[1]
            self.record_ops.append((inst.get[vtype], inst.c, ctypes.addressof(vrs), n, base,
                                    stride, inst))

    # -- primitives --------------------------------------------------------

    def record(self, k, t):
        """Record row k at time t (outputs as they are now)."""
        if k >= self.capacity:
            self.grow()
        self.time_rec[k] = t
        for get, c, vrs, n, base, stride, inst in self.record_ops:
            st = get(c, vrs, n, base + k * stride)
            if st > 1:
                raise _Stop(inst.error(_getter_name(get, inst), st, t))
        self.nrows = k + 1

    def propagate(self, t, transfers=None):
        """Set inputs from their sources in dependency order (fixed-point on loops)."""
        transfers = self.transfers if transfers is None else transfers
        if self.loops:
            return self._iterate(t, transfers)
        _move(transfers, t)

    def _iterate(self, t, transfers):
        tol = self.loop_tolerance
        previous = None
        for iteration in range(self.loop_max_iterations):
            values = []
            for tr in transfers:
                st = tr.get(tr.src_c, tr.svr_a, tr.n, tr.buf_a)
                if st > 1:
                    raise _Stop(tr.src.error(_TYPES[tr.vtype][2], st, t))
                values.extend(tr.buf[: tr.n])
                st = tr.set(tr.dst_c, tr.dvr_a, tr.n, tr.buf_a)
                if st > 1:
                    raise _Stop(tr.dst.error(_TYPES[tr.vtype][3], st, t))
            if previous is not None and all(
                _close(a, b, tol) for a, b in zip(values, previous)
            ):
                self.loop_iterations = max(self.loop_iterations, iteration + 1)
                return
            previous = values
        raise AlgebraicLoopError(
            self.loops[0],
            " did not converge to %g in %d iterations at t = %.12g s"
            % (tol, self.loop_max_iterations, t),
        )

    # -- states for rollback -------------------------------------------------

    def save(self, t):
        states = []
        for inst in self.instances:
            s = ctypes.c_void_p()
            st = inst.get_state(inst.c, ctypes.addressof(s))
            if st > 1:
                self.free(states)
                raise _Stop(inst.error("fmi2GetFMUstate", st, t))
            states.append(s)
        return states

    def restore(self, states, t):
        for inst, s in zip(self.instances, states):
            st = inst.set_state(inst.c, s.value)
            if st > 1:
                raise _Stop(inst.error("fmi2SetFMUstate", st, t))

    def free(self, states):
        for inst, s in zip(self.instances, states):
            if s.value and not inst.fatal:
                inst.free_state(inst.c, ctypes.addressof(s))

    def close(self):
        """Reset every instance into the cache or free it; every one, even when one of
        them is interrupted (KeyboardInterrupt) -- which is raised after the last."""
        errors = []
        interrupt = None
        cache = getattr(self, "cache", None)
        for inst in self.instances:
            if inst is None:
                continue
            try:
                try:
                    kept = cache is not None and inst.release()
                except BaseException:
                    kept = False  # half reset: free it
                    raise
                finally:
                    if kept:
                        cache._put(inst)
                    else:
                        inst.close()
            except Exception as exc:  # pragma: no cover - freeing must not hide the result
                errors.append(exc)
            except KeyboardInterrupt as exc:
                if inst.fmu is not None:  # interrupted while freeing: finish it
                    try:
                        inst.close()
                    except BaseException:  # pragma: no cover
                        pass
                interrupt = interrupt or exc
        self.instances = []
        if interrupt is not None:
            raise interrupt
        return errors

    # -- result --------------------------------------------------------------

    def data(self):
        n = self.nrows
        dtype = [("time", np.float64)]
        for name, var in self.recorded:
            dtype.append(("%s.%s" % (name, var.name), _TYPES[var.type][1]))
        out = np.empty(n, dtype=dtype)
        out["time"] = self.time_rec[:n]
        for j, key in enumerate(self.real_cols):
            out[key] = self.real_rec[:n, j]
        for j, key in enumerate(self.int_cols):
            out[key] = self.int_rec[:n, j]
        return out


def _getter_name(getter, inst):
    """FMI name of one of ``inst``'s raw getters (for error messages)."""
    for vtype, fn in inst.get.items():
        if fn is getter:
            return _TYPES[vtype][2]
    return "fmi2Get"


def _close(a, b, tol):
    if isinstance(a, bytes) or isinstance(b, bytes):
        return a == b
    return abs(a - b) <= tol * max(1.0, abs(a))


class _Transfer:
    """One get + set of values from a source component to a destination."""

    __slots__ = ("level", "src", "dst", "vtype", "n", "svr", "dvr", "buf", "connections",
                 "get", "set", "src_c", "dst_c", "svr_a", "dvr_a", "buf_a")

    def __init__(self, level, src, dst, vtype, n, svr, dvr, buf, connections):
        self.level = level
        self.src = src
        self.dst = dst
        self.vtype = vtype
        self.n = n
        self.svr = svr
        self.dvr = dvr
        self.buf = buf
        self.connections = connections
        self.get = src.get[vtype]
        self.set = dst.set[vtype]
        self.src_c = src.c
        self.dst_c = dst.c
        self.svr_a = ctypes.addressof(svr)
        self.dvr_a = ctypes.addressof(dvr)
        self.buf_a = ctypes.addressof(buf)


def _move(transfers, t):
    """Copy each transfer's source values to its destination (one get, one set)."""
    for tr in transfers:
        st = tr.get(tr.src_c, tr.svr_a, tr.n, tr.buf_a)
        if st > 1:
            raise _Stop(tr.src.error(_TYPES[tr.vtype][2], st, t))
        st = tr.set(tr.dst_c, tr.dvr_a, tr.n, tr.buf_a)
        if st > 1:
            raise _Stop(tr.dst.error(_TYPES[tr.vtype][3], st, t))
