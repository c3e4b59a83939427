"""The embedded runtime's module swap while another thread imports (fmu_src/runtime/runtime.py).

An FMU's bundle puts its modules into ``sys.modules`` for an instantiation
and takes them out again. A Dask worker (or any multi-threaded host) may
import a module in another thread meanwhile: the swap must not iterate over
``sys.modules`` while it can change (seen once in a LocalCluster sweep as
``RuntimeError: dictionary changed size during iteration``).
"""

import importlib.util
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _runtime_module():
    spec = importlib.util.spec_from_file_location(
        "moto_cosim_runtime_under_test", REPO / "fmu_src" / "runtime" / "runtime.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_module_swap_survives_imports_of_another_thread(tmp_path):
    runtime = _runtime_module()
    resources = tmp_path / "resources"
    resources.mkdir()
    (resources / "slavemodule.txt").write_text("swapmodel\n")
    (resources / "swapmodel.py").write_text(
        "class Fmi2Slave:\n    pass\n\nclass swapmodel(Fmi2Slave):\n    pass\n")

    class Busy(runtime._Bundle):
        """A bundle whose name test runs while 'another thread' imports a module."""

        calls = 0

        def _mine(self, name):
            Busy.calls += 1
            sys.modules["moto_cosim_swap_test_%d" % Busy.calls] = sys  # an import elsewhere
            return super()._mine(name)

    try:
        bundle = Busy(str(resources))
        assert bundle.cls.__name__ == "swapmodel"
        with bundle.active():
            assert sys.modules["swapmodel"] is bundle.module
        assert "swapmodel" not in sys.modules  # taken out again
        assert Busy.calls > len(bundle.modules)
    finally:
        for name in [n for n in list(sys.modules) if n.startswith("moto_cosim_swap_test_")]:
            del sys.modules[name]
