"""The in-memory co-simulation system: components, connections, parameters, resolution.

A :class:`System` is what the master (:mod:`moto_cosim.master`) runs: named
components, each an FMI 2.0 co-simulation FMU with parameter values, the
connections from outputs to inputs, and a default experiment
(:class:`Experiment`: start, stop, macro step, coupling scheme). It is built
in Python::

    system = System("closed_loop")
    system.add_component("plant", "build/fmu/MotorcyclePlant.fmu", {"alpha0": 0.1})
    system.add_component("controller", "build/fmu/StateFeedbackController.fmu")
    system.connect("plant.beta", "controller.beta")
    system.connect("controller.u", "plant.u")

or read from an SSP 1.0 file (:func:`moto_cosim.ssp.read_system`, which also
writes it, :func:`moto_cosim.ssp.write_system`); this module knows nothing of
the file format.

Every error in a system -- a missing FMU file, an unknown connector, a
connection that starts at an input or ends at an output, an input fed twice,
a type mismatch, a duplicate component name, an unknown or unsettable
parameter -- is found by :meth:`System.resolve` before anything runs, and
reported in one :class:`moto_cosim.errors.SystemDefinitionError` (a
``ValueError``) whose problems each name the component and the connector.
The resolution (:class:`ResolvedSystem`) reads the FMUs' model descriptions
(:func:`model_description`, cached per file version).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from pathlib import Path

from moto_cosim.errors import Problem, SystemDefinitionError

__all__ = [
    "System",
    "Component",
    "Connection",
    "Experiment",
    "Problem",
    "SystemDefinitionError",
    "ResolvedSystem",
    "ResolvedComponent",
    "ResolvedConnection",
    "model_description",
    "effective_experiment",
    "storage_type",
    "shape_of",
    "element_names",
]

#: Causalities whose values a system may set before initialization.
_SETTABLE = ("parameter", "input", "structuralParameter")

#: FMI 2.0 variable types and their SSP connector type names.
_SSC_TYPE = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
    # FMI 3.0 types: SSP 1.0 knows Real, Integer, Boolean, String, Enumeration, Binary
    "Float32": "Real",
    "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer",
    "UInt32": "Integer", "Int64": "Integer", "UInt64": "Integer",
    "Binary": "Binary",
}

#: FMI 3.0 variable types the master does not run (refused in one line, naming the variable).
_UNSUPPORTED3 = {"Clock": "FMI 3.0 clocks (scheduled execution, clocked partitions) are not "
                          "supported"}


# ---------------------------------------------------------------------------
# model descriptions, cached per file version

_MD_CACHE = {}
_MD_LOCK = threading.Lock()


def model_description(path) -> object:
    """Read (and cache) the model description of an FMU.

    The cache key is the absolute path with its modification time and size,
    so a rebuilt FMU is read again. The variables of an FMI 3.0 FMU carry the
    FMI 2.0 type names (Float64 -> Real, Int32 -> Integer): the master, the
    SSP files and the results use one vocabulary; ``md.fmiVersion`` tells the
    interface (:mod:`moto_cosim.instances3`).

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.

    Returns
    -------
    fmpy.model_description.ModelDescription
    """
    from fmpy import read_model_description

    path = Path(path).resolve()
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    with _MD_LOCK:
        md = _MD_CACHE.get(key)
    if md is None:
        md = read_model_description(str(path))
        if md.fmiVersion.startswith("3"):
            for v in md.modelVariables:  # one vocabulary of types for the master
                v.type = _FMI3_TYPES.get(v.type, v.type)
        with _MD_LOCK:
            _MD_CACHE[key] = md
    return md


#: FMI 3.0 types -> the FMI 2.0 names the master and the SSP files use (the other FMI 3.0
#: types -- Float32, Int8 .. UInt64, Binary, Enumeration, Clock -- keep their names).
_FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


def is_fmi3(md) -> bool:
    """True for an FMI 3.0 model description."""
    return str(getattr(md, "fmiVersion", "")).startswith("3")


def storage_type(var, md) -> str:
    """The FMI type whose get/set functions move ``var`` (an FMI 2.0 Enumeration is an
    Integer, an FMI 3.0 Enumeration an Int64)."""
    if var.type == "Enumeration":
        return "Int64" if is_fmi3(md) else "Integer"
    return var.type


def shape_of(rc, var) -> tuple:
    """The array shape of ``var`` (``()`` for a scalar): FMI 3.0 ``<Dimension>`` sizes,
    fixed (``start``) or from a structural parameter (its value in the run, else its
    start value)."""
    dims = getattr(var, "dimensions", None) or []
    if not dims:
        return ()
    shape = []
    values = {v.name: value for v, value in rc.parameters}
    by_vr = {}
    for v in rc.md.modelVariables:
        if v.alias is None:
            by_vr.setdefault(v.valueReference, v)
    for d in dims:
        if d.start is not None:
            shape.append(int(d.start))
            continue
        sp = by_vr.get(d.valueReference)
        if sp is None:
            raise ValueError("its <Dimension> refers to value reference %s, which is no "
                             "variable" % d.valueReference)
        size = values.get(sp.name, sp.start)
        try:
            shape.append(int(size))
        except (TypeError, ValueError):
            raise ValueError("its <Dimension> size %r (structural parameter %r) is not an "
                             "integer" % (size, sp.name)) from None
    return tuple(shape)


def element_names(name, shape) -> list:
    """``name`` for a scalar, else ``name[1]``, ``name[1,2]``, ... (1-based, row-major)."""
    if not shape:
        return [name]
    import itertools

    return ["%s[%s]" % (name, ",".join(str(i + 1) for i in idx))
            for idx in itertools.product(*(range(n) for n in shape))]


# ---------------------------------------------------------------------------
# the system


@dataclass
class Experiment:
    """Default experiment of a system.

    Attributes
    ----------
    start_time : float
        t0, s.
    stop_time : float or None
        End time, s.
    step : float or None
        Macro (communication) step h, s.
    algorithm : str or None
        Coupling scheme the system is meant to run with
        (see :data:`moto_cosim.master.ALGORITHMS`).
    """

    start_time: float = 0.0
    stop_time: object = None
    step: object = None
    algorithm: object = None

    def __post_init__(self):
        self.start_time = _finite_time("start_time", self.start_time)
        if self.stop_time is not None:
            self.stop_time = _finite_time("stop_time", self.stop_time)
            if not self.stop_time > self.start_time:
                raise SystemDefinitionError(
                    "experiment stop_time %r must be greater than start_time %r"
                    % (self.stop_time, self.start_time)
                )
        if self.step is not None:
            self.step = _finite_time("step", self.step)
            if not self.step > 0.0:
                raise SystemDefinitionError(
                    "experiment step must be > 0, got %r" % self.step
                )
        if self.algorithm is not None and not isinstance(self.algorithm, str):
            raise SystemDefinitionError(
                "experiment algorithm must be a string, got %r" % (self.algorithm,)
            )


def effective_experiment(system) -> "Experiment":
    """The system's experiment; for a system of one FMU, what it leaves open (stop time,
    step) taken from that FMU's own ``DefaultExperiment`` (its start time too when the
    system gives neither stop nor step)."""
    exp = system.experiment
    if len(system.components) != 1 or (exp.stop_time is not None and exp.step is not None):
        return exp
    (comp,) = system.components.values()
    try:
        de = model_description(comp.source).defaultExperiment
    except Exception:  # unreadable: System.resolve reports it
        return exp
    if de is None:
        return exp
    start, stop, step = exp.start_time, exp.stop_time, exp.step
    if stop is None and step is None and de.startTime is not None:
        start = float(de.startTime)
    if stop is None and de.stopTime is not None:
        stop = float(de.stopTime)
    if step is None and de.stepSize is not None:
        step = float(de.stepSize)
    try:
        return Experiment(start, stop, step, exp.algorithm)
    except SystemDefinitionError:
        return exp


def _finite_time(name, value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise SystemDefinitionError(
            "experiment %s must be a number of seconds, got %r" % (name, value)
        ) from None
    if not math.isfinite(value):
        raise SystemDefinitionError("experiment %s must be finite, got %r" % (name, value))
    return value


@dataclass
class Component:
    """An FMU instance of a system.

    Attributes
    ----------
    name : str
        Instance name, unique in the system, without '.'.
    source : Path
        The ``.fmu`` file (absolute).
    parameters : dict
        Variable name -> value set before initialization (overrides the
        FMU's start value): float, int, bool or str by the variable's type.
    connectors : dict or None
        Connector name -> (kind, type) as declared in an SSP file (None when
        built in Python); checked against the FMU.
    parameter_types : dict or None
        Parameter name -> SSP type ('Real', 'Integer', ...) as given in an
        SSP parameter set; checked against the FMU.
    connector_units, parameter_units : dict or None
        Connector or parameter name -> unit as declared in an SSP file
        (``unit`` of ``ssc:Real``, of ``ssv:Real``); checked against the
        FMU variable's unit.
    """

    name: str
    source: Path
    parameters: dict = field(default_factory=dict)
    connectors: object = None
    parameter_types: object = None
    connector_units: object = None
    parameter_units: object = None


@dataclass(frozen=True)
class Connection:
    """A connection from ``start_component.start_connector`` (an output) to
    ``end_component.end_connector`` (an input)."""

    start_component: str
    start_connector: str
    end_component: str
    end_connector: str

    @property
    def start(self) -> str:
        """``'component.connector'`` of the source."""
        return "%s.%s" % (self.start_component, self.start_connector)

    @property
    def end(self) -> str:
        """``'component.connector'`` of the destination."""
        return "%s.%s" % (self.end_component, self.end_connector)

    def __str__(self):
        return "%s -> %s" % (self.start, self.end)


def _split(name, what):
    if not isinstance(name, str) or "." not in name:
        raise SystemDefinitionError(
            "%s %r must be written 'component.variable'" % (what, name)
        )
    component, variable = name.split(".", 1)
    if not component or not variable:
        raise SystemDefinitionError(
            "%s %r must be written 'component.variable'" % (what, name)
        )
    return component, variable


class System:
    """A co-simulation system: components, connections, parameters, experiment.

    Parameters
    ----------
    name : str
        Name of the system (the SSD's name).
    experiment : Experiment or None
        Default experiment; ``Experiment()`` (t0 = 0, no stop, no step) if
        None.

    Attributes
    ----------
    components : dict
        Name -> :class:`Component`, in the order they were added.
    connections : list of Connection
    experiment : Experiment
    units : dict
        Unit name -> definition ``(kg, m, s, A, K, mol, cd, rad, factor,
        offset)`` of the units an SSP file defines (empty when built in
        Python); checked against the FMUs' unit definitions of the same name.
    """

    def __init__(self, name="system", experiment=None):
        if not isinstance(name, str) or not name:
            raise SystemDefinitionError("system name must be a non-empty string, got %r" % (name,))
        self.name = name
        self.components = {}
        self.connections = []
        self.experiment = Experiment() if experiment is None else experiment
        self.source = None
        self.units = {}

    def __repr__(self):
        return "System(%r, components=%r, connections=%d)" % (
            self.name,
            list(self.components),
            len(self.connections),
        )

    @property
    def parameters(self) -> dict:
        """Every parameter value, as a new dict 'component.variable' -> value."""
        return {"%s.%s" % (c.name, k): v for c in self.components.values()
                for k, v in c.parameters.items()}

    def add_component(self, name, fmu_path, parameters=None) -> None:
        """Add an FMU instance.

        Parameters
        ----------
        name : str
            Instance name: non-empty, unique in the system, without '.'.
        fmu_path : str or Path
            The ``.fmu`` file (checked by :meth:`resolve`).
        parameters : dict or None
            Variable name -> value, set before initialization.

        Returns
        -------
        Component

        Raises
        ------
        SystemDefinitionError
            For a duplicate or malformed name.
        ArgumentTypeError
            (a TypeError) for an FMU path that is not a str or Path, or
            parameters that are not a dict.
        """
        if not isinstance(name, str) or not name or "." in name or name != name.strip():
            raise SystemDefinitionError(
                Problem(name, None, "component name %r must be a non-empty string "
                        "without '.' or surrounding blanks" % (name,))
            )
        if name in self.components:
            raise SystemDefinitionError(
                Problem(name, None, "duplicate component name %r" % name)
            )
        _check_component_arguments(name, fmu_path, parameters)
        component = Component(name, Path(fmu_path).absolute(), dict(parameters or {}))
        self.components[name] = component
        return component

    def connect(self, start, end) -> None:
        """Connect output ``start`` to input ``end`` ('component.variable').

        Returns
        -------
        Connection
        """
        connection = Connection(*_split(start, "connection start"), *_split(end, "connection end"))
        self.connections.append(connection)
        return connection

    def set_parameter(self, name, value) -> None:
        """Set parameter ``name`` ('component.variable') to ``value``."""
        component, variable = _split(name, "parameter")
        if component not in self.components:
            raise SystemDefinitionError(
                Problem(component, variable, "parameter %r: no component named %r"
                        % (name, component))
            )
        self.components[component].parameters[variable] = value

    def copy(self) -> "System":
        """A copy whose components, parameters and connections can be changed freely."""
        other = System(self.name, Experiment(**vars(self.experiment)))
        for c in self.components.values():
            other.components[c.name] = Component(
                c.name, c.source, dict(c.parameters),
                None if c.connectors is None else dict(c.connectors),
                None if c.parameter_types is None else dict(c.parameter_types),
                None if c.connector_units is None else dict(c.connector_units),
                None if c.parameter_units is None else dict(c.parameter_units),
            )
        other.connections = list(self.connections)
        other.source = self.source
        other.units = dict(self.units)
        return other

    def resolve(self, parameters=None) -> "ResolvedSystem":
        """Check the system against its FMUs' model descriptions.

        Parameters
        ----------
        parameters : dict or None
            Extra 'component.variable' -> value overrides (the system is not
            changed).

        Returns
        -------
        ResolvedSystem

        Raises
        ------
        SystemDefinitionError
            Listing every problem found, each naming component and connector.
        """
        return _resolve(self, parameters or {})


# ---------------------------------------------------------------------------
# resolution against the model descriptions


@dataclass
class ResolvedComponent:
    """A component with its model description (see :meth:`System.resolve`).

    Attributes
    ----------
    name : str
    source : Path
    md : fmpy.model_description.ModelDescription
    variables : dict
        Name -> fmpy ModelVariable.
    parameters : list of (ModelVariable, value)
        Values converted to the variable's type, in model-description order.
    """

    name: str
    source: Path
    md: object
    variables: dict
    parameters: list
    shapes: dict = field(default_factory=dict)

    def shape(self, var) -> tuple:
        """The array shape of ``var`` in this run (``()`` for a scalar)."""
        return self.shapes.get(var.name, ())

    def size(self, var) -> int:
        """The number of elements of ``var`` (1 for a scalar)."""
        n = 1
        for d in self.shapes.get(var.name, ()):
            n *= d
        return n

    @property
    def inputs(self) -> list:
        """Input variables, in model-description order."""
        return [v for v in self.md.modelVariables if v.causality == "input"]

    @property
    def outputs(self) -> list:
        """Output variables, in model-description order."""
        return [v for v in self.md.modelVariables if v.causality == "output"]

    def dependencies(self, output) -> list:
        """Names of the inputs ``output`` depends on directly.

        From the model description's ModelStructure; an output listed
        without ``dependencies`` (or not listed) depends on every input.
        """
        inputs = [v.name for v in self.inputs]
        for unknown in self.md.outputs:
            if unknown.variable is output or unknown.variable.name == output.name:
                if unknown.dependencies is None:
                    return inputs
                return [d.name for d in unknown.dependencies if d.causality == "input"]
        return inputs


@dataclass
class ResolvedConnection:
    """A connection with both ends' variables."""

    connection: Connection
    start: ResolvedComponent
    start_variable: object
    end: ResolvedComponent
    end_variable: object
    units: object = None  # moto_cosim.units.UnitCheck of the two ends

    @property
    def conversion(self):
        """``(scale, shift)`` of a unit conversion on the way (``y_to = scale * y_from +
        shift``), or None."""
        u = self.units
        return (u.scale, u.shift) if u is not None and u.verdict == "converted" else None


@dataclass
class ResolvedSystem:
    """A system checked against its FMUs (what the master runs)."""

    system: System
    components: dict
    connections: list


def _type_of(variable, md=None):
    if variable.type == "Enumeration":
        return "Enumeration3" if md is not None and is_fmi3(md) else "Integer"
    return variable.type


def _type_name(variable, md):
    """The type as the FMU names it (FMI 3.0: Float64, Int32; FMI 2.0: Real, Integer)."""
    if is_fmi3(md):
        return {"Real": "Float64", "Integer": "Int32",
                "Enumeration": "Enumeration (FMI 3.0: an Int64)"}.get(variable.type,
                                                                     variable.type)
    if variable.type == "Enumeration":
        return "Enumeration (FMI 2.0: an Integer)"
    return variable.type


def _shape_name(shape):
    return "a scalar" if not shape else "an array of shape [%s]" % ", ".join(map(str, shape))


def _shapes(rc, problems):
    """The shapes of ``rc``'s array variables (structural sizes from the run's values);
    convert the array parameters whose size was structural."""
    for v in rc.md.modelVariables:
        if not getattr(v, "dimensions", None):
            continue
        try:
            rc.shapes[v.name] = shape_of(rc, v)
        except ValueError as exc:
            problems.append(Problem(rc.name, v.name, "component %r: array %r: %s"
                                    % (rc.name, v.name, exc)))
    from moto_cosim.values import convert

    for i, (var, value) in enumerate(rc.parameters):
        if var.dimensions and any(d.start is None for d in var.dimensions) \
                and var.name in rc.shapes:
            try:
                rc.parameters[i] = (var, convert(storage_type(var, rc.md), value,
                                                 rc.shapes[var.name],
                                                 lambda x, var=var: _convert(var, x)))
            except (TypeError, ValueError) as exc:
                problems.append(Problem(rc.name, var.name, "component %r: parameter %r (%s): "
                                        "bad value %r: %s" % (rc.name, var.name, var.type,
                                                              value, exc)))


def _convert(variable, value):
    """Convert ``value`` to the Python type of FMI ``variable``; raise ValueError."""
    vtype = variable.type
    if vtype == "Real":
        if isinstance(value, bool):
            raise ValueError("a Real parameter takes a number, not a bool")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError("a Real parameter must be finite")
        return value
    if vtype in ("Integer", "Enumeration"):
        if isinstance(value, str):
            value = value.strip()
            number = int(value)
        elif isinstance(value, bool):
            raise ValueError("an Integer parameter takes an integer, not a bool")
        else:
            number = int(value)
            if number != value:
                raise ValueError("%r is not an integer" % (value,))
        if not -(2 ** 31) <= number < 2 ** 31:
            raise ValueError("%r is outside the 32-bit range of fmi2Integer" % number)
        return number
    if vtype == "Boolean":
        if isinstance(value, str):
            text = value.strip().lower()
            if text in ("true", "1"):
                return True
            if text in ("false", "0"):
                return False
            raise ValueError("%r is not a Boolean (true/false/1/0)" % value)
        if isinstance(value, (bool, int)) and value in (0, 1):
            return bool(value)
        try:
            import numpy as np

            if isinstance(value, np.bool_):
                return bool(value)
        except ImportError:  # pragma: no cover - numpy is a dependency
            pass
        raise ValueError("%r is not a Boolean" % (value,))
    if vtype == "String":
        if not isinstance(value, str):
            raise ValueError("a String parameter takes a str, got %r" % (value,))
        return value
    raise ValueError("variables of type %s cannot be set" % vtype)


def variable_unit(var):
    """The unit of an FMU variable (its own or its declared type's), or None."""
    unit = getattr(var, "unit", None)
    if not unit and getattr(var, "declaredType", None) is not None:
        unit = var.declaredType.unit
    return unit or None


#: Attributes of a BaseUnit, in the order of a unit definition tuple.
BASE_UNIT = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")


def fmu_unit_definition(md, name):
    """(kg, m, s, A, K, mol, cd, rad, factor, offset) of unit ``name`` in an FMU, or None."""
    for u in getattr(md, "unitDefinitions", None) or []:
        if u.name == name:
            bu = u.baseUnit
            if bu is None:
                return (0,) * 8 + (1.0, 0.0)
            return tuple(int(getattr(bu, a) or 0) for a in BASE_UNIT[:8]) + (
                float(bu.factor), float(bu.offset))
    return None


def _unit_text(definition):
    parts = ["%s^%d" % (a, e) if e != 1 else a
             for a, e in zip(BASE_UNIT[:8], definition[:8]) if e]
    text = ".".join(parts) or "1"
    if definition[8] != 1.0:
        text = "%r %s" % (definition[8], text)
    if definition[9] != 0.0:
        text += " + %r" % definition[9]
    return text


def _unit_problem(system, md, var, unit):
    """Why ``unit`` (declared in the SSP file) is not the FMU variable's, or ''."""
    fmu = variable_unit(var)
    if var.type not in ("Real", "Float32"):
        return "but the FMU variable is %s (only a Real or Float32 has a unit)" % var.type
    if fmu is None:
        return "but the FMU variable has no unit"
    if fmu != unit:
        return "but the FMU variable's unit is %r (unit mismatch)" % fmu
    ours, theirs = getattr(system, "units", {}).get(unit), fmu_unit_definition(md, unit)
    if ours is not None and theirs is not None and ours != theirs:
        return ("but the system file defines %r as %s and the FMU as %s (unit mismatch)"
                % (unit, _unit_text(ours), _unit_text(theirs)))
    return ""


def _a(noun):
    """``'an input'``, ``'a parameter'``: the noun with its article."""
    return ("an " if noun[:1] in "aeiou" else "a ") + noun


def _check_component_arguments(name, fmu_path, parameters) -> None:
    """ArgumentTypeError for an FMU path or parameters of the wrong type (add_component)."""
    import os
    from collections.abc import Mapping

    from moto_cosim.errors import ArgumentTypeError

    if not isinstance(fmu_path, (str, os.PathLike)) or not str(fmu_path).strip():
        raise ArgumentTypeError("add_component(%r, ...): the FMU must be the path of an .fmu "
                                "file (a str or Path), got %r" % (name, fmu_path))
    if parameters is not None and not isinstance(parameters, Mapping):
        raise ArgumentTypeError("add_component(%r, ...): parameters must be a dict "
                                "{variable: value}, got %r" % (name, parameters))


def _not_a_file(source) -> str:
    """Why ``source`` is not an FMU file: it does not exist, or what it is instead."""
    import os

    from moto_cosim.untrusted import UntrustedFileError, check_regular_file

    if source is None or not os.path.lexists(source):
        return "FMU file %s does not exist" % source

    try:
        check_regular_file(source, None, "FMU file")
    except UntrustedFileError as exc:
        if Path(source).is_dir():
            return "%s (an FMU is a zip archive; a folder of an extracted FMU is not read)" % exc
        return str(exc)
    return "FMU file %s is not a regular file" % source


def _resolve(system, overrides):
    problems = []
    components = {}
    for name, comp in system.components.items():
        if comp.source is None or not Path(comp.source).is_file():
            problems.append(Problem(name, None, "component %r: %s" % (name, _not_a_file(
                comp.source))))
            continue
        from moto_cosim.untrusted import UntrustedFileError, check_zip

        try:  # declared sizes, compression ratio, duplicate members: before it is read
            check_zip(comp.source, "FMU file").close()
        except UntrustedFileError as exc:
            problems.append(Problem(name, None, "component %r: %s" % (name, exc)))
            continue
        try:
            md = model_description(comp.source)
        except Exception as exc:  # fmpy raises plain Exception / ValidationError
            problems.append(Problem(name, None, "component %r: cannot read the model "
                                    "description of %s: %s" % (name, comp.source, exc)))
            continue
        if md.fmiVersion not in ("2.0", "3.0"):
            problems.append(Problem(name, None, "component %r: %s is FMI %s; FMI 2.0 and "
                                    "3.0 are supported" % (name, comp.source, md.fmiVersion)))
            continue
        if md.coSimulation is None:
            problems.append(Problem(name, None, "component %r: %s has no Co-Simulation "
                                    "interface" % (name, comp.source)))
            continue
        variables = {v.name: v for v in md.modelVariables}
        unsupported = [(v, _UNSUPPORTED3[v.type]) for v in md.modelVariables
                       if v.type in _UNSUPPORTED3] + [
            (v, "a clocked variable (its clocks: %s); %s" % (
                " ".join(map(str, v.clocks)), _UNSUPPORTED3["Clock"]))
            for v in md.modelVariables if getattr(v, "clocks", None)]
        if unsupported:
            v, why = unsupported[0]
            problems.append(Problem(name, v.name, "component %r: variable %r of %s is %s%s"
                                    % (name, v.name, comp.source.name,
                                       "a Clock: " if v.type == "Clock" else "", why)))
            continue
        components[name] = ResolvedComponent(name, Path(comp.source), md, variables, [])

        # connectors declared in an SSP file must exist in the FMU, same kind and type
        for cname, (kind, ctype) in (comp.connectors or {}).items():
            var = variables.get(cname)
            if var is None:
                problems.append(Problem(name, cname, "component %r: unknown connector %r "
                                        "(the FMU %s has no such variable)"
                                        % (name, cname, comp.source.name)))
                continue
            if kind is not None and kind != var.causality:
                problems.append(Problem(name, cname, "component %r: connector %r is declared "
                                        "%r but the FMU variable has causality %r"
                                        % (name, cname, kind, var.causality)))
            if ctype is not None and ctype != _SSC_TYPE.get(var.type):
                problems.append(Problem(name, cname, "component %r: connector %r is declared "
                                        "%s but the FMU variable is %s (type mismatch)"
                                        % (name, cname, ctype, var.type)))
                continue
            unit = (comp.connector_units or {}).get(cname)
            if unit is not None:
                text = _unit_problem(system, md, var, unit)
                if text:
                    problems.append(Problem(name, cname, "component %r: connector %r has unit "
                                            "%r %s" % (name, cname, unit, text)))

    # parameters (system values, then call overrides)
    merged = {name: dict(comp.parameters) for name, comp in system.components.items()}
    for key, value in overrides.items():
        try:
            cname, vname = _split(key, "parameter")
        except SystemDefinitionError as exc:
            problems.append(Problem(None, key, str(exc)))
            continue
        if cname not in system.components:
            problems.append(Problem(cname, vname, "parameter %r: no component named %r"
                                    % (key, cname)))
            continue
        merged[cname][vname] = value
    for cname, values in merged.items():
        rc = components.get(cname)
        if rc is None:
            continue
        declared_types = system.components[cname].parameter_types or {}
        for vname, value in values.items():
            var = rc.variables.get(vname)
            if var is None:
                problems.append(Problem(cname, vname, "component %r has no parameter %r"
                                        % (cname, vname)))
                continue
            ptype = declared_types.get(vname)
            if ptype is not None and ptype != _SSC_TYPE.get(var.type):
                problems.append(Problem(cname, vname, "component %r: parameter %r is given "
                                        "as %s but the FMU variable is %s (type mismatch)"
                                        % (cname, vname, ptype, var.type)))
                continue
            unit = (system.components[cname].parameter_units or {}).get(vname)
            if unit is not None:
                text = _unit_problem(system, rc.md, var, unit)
                if text:
                    problems.append(Problem(cname, vname, "component %r: parameter %r is given "
                                            "in unit %r %s" % (cname, vname, unit, text)))
                    continue
            if var.causality not in _SETTABLE or var.variability == "constant":
                problems.append(Problem(cname, vname, "component %r: %r is a %s %s variable "
                                        "and cannot be set as a parameter"
                                        % (cname, vname, var.variability or "", var.causality)))
                continue
            try:
                if var.dimensions or is_fmi3(rc.md):
                    from moto_cosim.values import convert

                    shape = var.shape if var.dimensions else ()
                    if var.dimensions and any(d.start is None for d in var.dimensions):
                        shape = None  # a structural size: checked once they are all known
                    converted = (value if shape is None else
                                 convert(storage_type(var, rc.md), value, shape,
                                         lambda x, var=var: _convert(var, x)))
                else:
                    converted = _convert(var, value)
            except (TypeError, ValueError) as exc:
                problems.append(Problem(cname, vname, "component %r: parameter %r (%s): bad "
                                        "value %r: %s" % (cname, vname, var.type, value, exc)))
                continue
            rc.parameters.append((var, converted))
        order = {v.name: i for i, v in enumerate(rc.md.modelVariables)}
        rc.parameters.sort(key=lambda p: order[p[0].name])
        _shapes(rc, problems)

    # connections
    resolved = []
    fed = {}
    for conn in system.connections:
        ends = []
        for role, cname, vname in (
            ("from", conn.start_component, conn.start_connector),
            ("to", conn.end_component, conn.end_connector),
        ):
            if cname not in system.components:
                problems.append(Problem(cname, vname, "connection %s: unknown component %r"
                                        % (conn, cname)))
                ends.append(None)
                continue
            rc = components.get(cname)
            if rc is None:  # its FMU is already reported
                ends.append(None)
                continue
            var = rc.variables.get(vname)
            declared = system.components[cname].connectors
            if var is None or (declared is not None and vname not in declared):
                problems.append(Problem(cname, vname, "connection %s: unknown connector %r "
                                        "of component %r" % (conn, vname, cname)))
                ends.append(None)
                continue
            if role == "from" and var.causality != "output":
                problems.append(Problem(cname, vname, "connection %s: it starts at %s, %s of "
                                        "component %r; a connection must start at an output"
                                        % (conn, conn.start, _a(var.causality), cname)))
                ends.append(None)
                continue
            if role == "to" and var.causality != "input":
                problems.append(Problem(cname, vname, "connection %s: it ends at %s, %s of "
                                        "component %r; a connection must end at an input"
                                        % (conn, conn.end, _a(var.causality), cname)))
                ends.append(None)
                continue
            ends.append((rc, var))
        if None in ends:
            continue
        (src, svar), (dst, dvar) = ends
        if _type_of(svar, src.md) != _type_of(dvar, dst.md):
            problems.append(Problem(dst.name, dvar.name, "connection %s: type mismatch, %s is "
                                    "%s but %s is %s%s"
                                    % (conn, conn.start, _type_name(svar, src.md), conn.end,
                                       _type_name(dvar, dst.md),
                                       " (SSP connects variables of the same type only)"
                                       if svar.type not in ("Real", "Integer", "Boolean",
                                                            "String", "Enumeration")
                                       or dvar.type not in ("Real", "Integer", "Boolean",
                                                            "String", "Enumeration")
                                       else "")))
            continue
        if src.shape(svar) != dst.shape(dvar):
            problems.append(Problem(dst.name, dvar.name, "connection %s: shape mismatch, %s is "
                                    "%s but %s is %s"
                                    % (conn, conn.start, _shape_name(src.shape(svar)),
                                       conn.end, _shape_name(dst.shape(dvar)))))
            continue
        rconn = ResolvedConnection(conn, src, svar, dst, dvar)
        from moto_cosim.units import check as _check_units

        rconn.units = _check_units(system, rconn)
        if rconn.units.verdict == "incompatible":
            problems.append(Problem(dst.name, dvar.name, "connection %s: incompatible units: %s"
                                    % (conn, rconn.units.reason)))
            continue
        fed.setdefault(conn.end, []).append(conn)
        resolved.append(rconn)
    for end, conns in fed.items():
        if len(conns) > 1:
            cname, vname = _split(end, "input")
            problems.append(Problem(cname, vname, "input %s of component %r is fed %d times: "
                                    "from %s" % (end, cname, len(conns),
                                                 ", ".join(c.start for c in conns))))
    if problems:
        raise SystemDefinitionError(problems, source=system.source)
    return ResolvedSystem(system, components, resolved)
