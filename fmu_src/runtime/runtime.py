"""Python half of the moto_cosim FMI runtime (standard library only).

The C half (``fmi2.c``, ``pyruntime.c``) compiles this file into each FMU's
binary and runs it once per interpreter and runtime version, as the module
``moto_cosim_fmi_runtime_<id>`` (``id``: a hash of the runtime's sources, so
FMUs built by different versions of the runtime do not meet; a binary that is
unloaded and loaded again finds what it loaded before). The C half calls the
functions below and, on the hot paths (``fmi2GetReal``/``fmi2SetReal``,
``fmi2DoStep``), the callables that :func:`instantiate` hands back.

What this half does:

* loads the FMU's Python module from its ``resources/`` folder with the
  modules it brings (its script, project files, the embedded ``pythonfmu``)
  *kept apart* from every other FMU and from the host: while the module and
  its instances are created, the folder's own top-level names are swapped into
  ``sys.modules`` and its folder is first on ``sys.path``; afterwards the
  previous entries are put back. Two FMUs whose modules have the same name,
  or a host that imported a module of the same name, do not collide;
* keeps one loaded module per ``resources/`` folder, shared by the instances
  of that folder (a module is executed once, not at every instantiation);
  a folder that was deleted and has no live instance is forgotten;
* finds the slave class: the class named after the module (the FMI
  ``modelIdentifier``), else the only ``Fmi2Slave`` subclass the module
  defines;
* describes an exception in one line (``ZeroDivisionError: text``) and its
  traceback for the log.
"""

import os
import sys
import threading
import traceback

_LOCK = threading.RLock()
_BUNDLES = {}  # real path of resources/ -> _Bundle

#: Type codes shared with the C half.
REAL, INTEGER, BOOLEAN, STRING = 0, 1, 2, 3


class RuntimeLoadError(ImportError):
    """The FMU's Python module or slave class cannot be loaded."""


def resources_path(location):
    """The folder of an ``fmuResourceLocation`` (a file URI or a plain path)."""
    from urllib.parse import unquote, urlparse

    if not location:
        raise RuntimeLoadError("fmi2Instantiate: no fmuResourceLocation was given")
    if location.startswith("file:"):
        parsed = urlparse(location)
        if parsed.netloc not in ("", "localhost"):
            raise RuntimeLoadError(
                "fmuResourceLocation %r: only local file URIs are supported" % location)
        path = unquote(parsed.path)
    else:
        path = location
    if not os.path.isdir(path):
        raise RuntimeLoadError(
            "fmuResourceLocation %r: the folder %s does not exist" % (location, path))
    return os.path.realpath(path)


def _own_names(folder):
    """Top-level module names that ``folder`` provides."""
    names = set()
    for entry in os.listdir(folder):
        full = os.path.join(folder, entry)
        stem, ext = os.path.splitext(entry)
        if ext in (".py", ".pyc") or (ext == ".so" and "." not in stem):
            names.add(stem)
        elif ext == ".so":
            names.add(stem.split(".")[0])
        elif os.path.isdir(full) and entry.isidentifier():
            names.add(entry)
    return names


class _Bundle:
    """The module of one ``resources/`` folder and the modules it brought."""

    def __init__(self, folder):
        self.folder = folder
        self.names = _own_names(folder)
        self.modules = {}
        self.live = 0
        try:
            with open(os.path.join(folder, "slavemodule.txt"), encoding="utf-8") as fh:
                self.module_name = fh.readline().strip()
        except OSError as exc:
            raise RuntimeLoadError(
                "%s: cannot read slavemodule.txt (the name of the FMU's Python "
                "module): %s" % (folder, exc)) from None
        if not self.module_name.isidentifier():
            raise RuntimeLoadError("%s: slavemodule.txt names no module: %r"
                                   % (folder, self.module_name))
        self.names.add(self.module_name)
        self.guid = _model_guid(os.path.dirname(folder))
        with self.active():
            import importlib

            importlib.invalidate_caches()
            self.module = importlib.import_module(self.module_name)
        self.cls = _slave_class(self.module)

    def _mine(self, name):
        return name.partition(".")[0] in self.names

    def active(self):
        return _Active(self)


class _Active:
    """Context: the bundle's modules in ``sys.modules``, its folder on ``sys.path``."""

    def __init__(self, bundle):
        self.bundle = bundle
        self.saved = None

    def __enter__(self):
        # Not under the global import lock: an import of another thread that
        # waits for it while holding a module lock this import needs would
        # deadlock. The swap is short and happens only at instantiation; FMU
        # loads of several threads take turns (_LOCK).
        _LOCK.acquire()
        b = self.bundle
        try:
            self.saved = {k: sys.modules.pop(k) for k in list(sys.modules) if b._mine(k)}
            sys.modules.update(b.modules)
            sys.path.insert(0, b.folder)
        except BaseException:
            self._restore()
            raise
        return self

    def __exit__(self, *exc):
        self._restore()

    def _restore(self):
        b = self.bundle
        try:
            sys.path.remove(b.folder)
        except ValueError:
            pass
        try:
            if self.saved is not None:
                for k in [k for k in sys.modules if b._mine(k)]:
                    b.modules[k] = sys.modules.pop(k)
                sys.modules.update(self.saved)
        finally:
            _LOCK.release()


def _is_slave_class(obj):
    return isinstance(obj, type) and any(
        c.__name__ == "Fmi2Slave" for c in obj.__mro__[1:])


def _slave_class(module):
    cls = getattr(module, module.__name__, None)
    if _is_slave_class(cls):
        return cls
    own = [v for v in vars(module).values()
           if _is_slave_class(v) and v.__module__ == module.__name__]
    if len(own) == 1:
        return own[0]
    raise RuntimeLoadError(
        "module %r defines %s: the FMU's slave class must be named %r or be the only "
        "Fmi2Slave subclass of the module"
        % (module.__name__, "no Fmi2Slave subclass" if not own else
           "several Fmi2Slave subclasses (%s)" % ", ".join(c.__name__ for c in own),
           module.__name__))


def _model_guid(unzipped):
    """The ``guid`` (FMI 2.0) or ``instantiationToken`` (FMI 3.0) of the
    ``modelDescription.xml`` next to ``resources/`` (None if absent)."""
    path = os.path.join(unzipped, "modelDescription.xml")
    if not os.path.isfile(path):
        return None
    from xml.etree.ElementTree import iterparse

    try:
        with open(path, "rb") as fh:  # closed at once, not when the parser is collected
            for _, element in iterparse(fh, events=("start",)):
                return element.get("guid") or element.get("instantiationToken")
    except Exception as exc:
        raise RuntimeLoadError("%s: cannot read the model description: %s" % (path, exc))
    return None


def _bundle(folder):
    with _LOCK:
        for key in [k for k, b in _BUNDLES.items() if b.live == 0 and not os.path.isdir(k)]:
            del _BUNDLES[key]
        bundle = _BUNDLES.get(folder)
        if bundle is None:
            bundle = _BUNDLES[folder] = _Bundle(folder)
        return bundle


def _base_method(cls, name):
    for c in cls.__mro__:
        if c.__name__ == "Fmi2Slave":
            return c.__dict__.get(name)
    return None


def _tables(slave):
    """Per value reference: type code, getter, setter (for the C fast path).

    ``None`` for the getters (setters) when the class overrides
    ``get_real`` (``set_real``): then the C half calls the method instead.
    """
    cls = type(slave)
    variables = slave.vars
    size = (max(variables) + 1) if variables else 0
    kinds, getters, setters = [-1] * size, [None] * size, [None] * size
    codes = {"Real": REAL, "Integer": INTEGER, "Boolean": BOOLEAN, "String": STRING}
    for vr, var in variables.items():
        kinds[vr] = next((codes[c.__name__] for c in type(var).__mro__
                          if c.__name__ in codes), -1)
        getters[vr] = var.getter
        setters[vr] = var.setter
    fast_get = getattr(cls, "get_real", None) is _base_method(cls, "get_real")
    fast_set = getattr(cls, "set_real", None) is _base_method(cls, "set_real")
    return (tuple(kinds), tuple(getters) if fast_get else None,
            tuple(setters) if fast_set else None)


def _log_queue(slave):
    queue = getattr(slave, "log_queue", None)
    return queue if isinstance(queue, list) else []


def instantiate(location, instance_name, visible, guid=""):
    """Create a slave of the FMU at ``location`` (fmi2Instantiate).

    ``guid`` is checked against the model description next to the
    ``resources/`` folder, when there is one.

    Returns
    -------
    tuple
        ``(slave, log_queue, kinds, getters, setters, methods)``, where
        ``methods`` holds the bound methods the C half calls, in the order
        of ``METHODS``.
    """
    folder = resources_path(location)
    bundle = _bundle(folder)
    if bundle.guid and not guid:
        raise RuntimeLoadError(
            "no GUID (instantiation token) given to the instantiation: this FMU's is %s (in "
            "%s)" % (bundle.guid, os.path.join(os.path.dirname(folder), "modelDescription.xml")))
    if guid and bundle.guid and guid != bundle.guid:
        raise RuntimeLoadError(
            "the GUID %s given to fmi2Instantiate is not this FMU's (%s, in %s): the host "
            "mixes up the FMU's files" % (guid, bundle.guid,
                                          os.path.join(os.path.dirname(folder),
                                                       "modelDescription.xml")))
    with bundle.active():
        slave = bundle.cls(instance_name=instance_name, resources=folder,
                           visible=bool(visible))
    with _LOCK:
        bundle.live += 1
    slave.__dict__.setdefault("_moto_runtime_bundle", bundle)
    return _handles(slave)


#: Slave methods called by the C half, in this order.
METHODS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode",
           "do_step", "terminate", "get_integer", "get_real", "get_boolean", "get_string",
           "set_integer", "set_real", "set_boolean", "set_string", "_get_fmu_state",
           "_set_fmu_state", "_fmu_state_to_bytes", "_fmu_state_from_bytes")


def _handles(slave):
    kinds, getters, setters = _tables(slave)
    methods = tuple(getattr(slave, m) for m in METHODS)
    return slave, _log_queue(slave), kinds, getters, setters, methods


def reset(slave):
    """fmi2Reset: a new slave of the same class, as after fmi2Instantiate."""
    bundle = slave.__dict__["_moto_runtime_bundle"]
    with bundle.active():
        fresh = bundle.cls(instance_name=slave.instance_name, resources=bundle.folder,
                           visible=getattr(slave, "visible", False))
    fresh.__dict__.setdefault("_moto_runtime_bundle", bundle)
    _drop(slave)
    return _handles(fresh)


def _drop(slave):
    # Break the slave's reference cycles (variables hold closures over the
    # slave) so that its memory returns without waiting for the cyclic GC.
    variables = getattr(slave, "vars", None)
    if isinstance(variables, dict):
        variables.clear()
    slave.__dict__.clear()


def free(slave):
    """fmi2FreeInstance: forget the slave (its module stays for the next one)."""
    bundle = slave.__dict__.get("_moto_runtime_bundle")
    if bundle is not None:
        with _LOCK:
            bundle.live -= 1
    _drop(slave)


def drain(queue):
    """The slave's queued log messages as ``(status, category, text)``; empties it."""
    out = []
    for msg in queue:
        status = getattr(msg, "status", 0)
        try:
            status = int(status)
        except (TypeError, ValueError):
            status = 0
        category = getattr(msg, "category", None)
        out.append((status, "" if category is None else str(category),
                    str(getattr(msg, "msg", msg))))
    del queue[:]
    return out


def describe(kind, value, tb):
    """``('Type: message', traceback text)`` of an exception."""
    name = getattr(kind, "__name__", str(kind))
    text = " ".join(str(value).split()) if value is not None else ""
    line = "%s: %s" % (name, text) if text else name
    try:
        trace = "".join(traceback.format_exception(kind, value, tb)).rstrip()
    except Exception:  # pragma: no cover - a broken exception object
        trace = line
    return line, trace
